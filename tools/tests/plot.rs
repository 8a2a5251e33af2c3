//! Behaviour of `tools::plot`: series from metrics lines, group resampling, glob expansion, and
//! what the rendered pictures show (sizes, curve colours, bands, text, legend placement).

use std::fs;
use std::path::PathBuf;

use image::{Rgb, RgbImage};
use protocol::metrics::Metrics;
use tools::Error;
use tools::plot::{
    self, BAND_ALPHA, Curve, PANEL_HEIGHT, PANEL_WIDTH, Panel, Series, TITLE_HEIGHT, curve_colour,
    expand_glob, named_metric, resample_group, series,
};

/// A fresh, empty directory for one test.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dtsil-plot-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn single(label: &str, points: &[(f64, f64)]) -> Series {
    Series {
        label: label.to_string(),
        points: points.to_vec(),
    }
}

fn line(env_steps: u64, best_return: Option<f64>) -> Metrics {
    Metrics {
        env_steps,
        best_return,
        distinct_embeddings: env_steps / 10,
        ..Metrics::default()
    }
}

#[test]
fn plot_series_takes_the_metric_where_it_has_a_value_sorted_by_env_steps() {
    let lines = [
        line(300, Some(2.0)),
        line(100, Some(1.0)),
        line(200, None),
        line(400, Some(f64::NAN)),
        line(50, Some(-1.5)),
    ];
    let s = series(&lines, "run", |m| m.best_return);
    assert_eq!(s.label, "run");
    assert_eq!(s.points, vec![(50.0, -1.5), (100.0, 1.0), (300.0, 2.0)]);
}

#[test]
fn plot_named_metric_reads_the_field_a_user_names() {
    let lines = [line(100, Some(1.0)), line(200, None)];
    let best = named_metric("best_return").unwrap();
    assert_eq!(series(&lines, "r", &best).points, vec![(100.0, 1.0)]);
    // Integer fields are numbers too.
    let distinct = named_metric("distinct_embeddings").unwrap();
    assert_eq!(
        series(&lines, "r", &distinct).points,
        vec![(100.0, 10.0), (200.0, 20.0)]
    );
    let Err(error) = named_metric("best_reward") else {
        panic!("an unknown metric was accepted");
    };
    assert!(matches!(error, Error::UnknownMetric { .. }), "{error}");
    let message = error.to_string();
    assert!(message.contains("\"best_reward\""), "{message}");
    assert!(message.contains("best_return"), "{message}");
}

#[test]
fn plot_group_resampling_gives_step_wise_mean_min_max_on_the_grid() {
    let a = single("a", &[(0.0, 1.0), (10.0, 3.0)]);
    // Out of order on purpose: resampling must not rely on sorted input.
    let b = single("b", &[(20.0, 9.0), (0.0, 5.0), (5.0, 7.0)]);
    let stats = resample_group(&[a, b], 5);
    let rows: Vec<(f64, f64, f64, f64, usize)> = stats
        .iter()
        .map(|p| (p.x, p.mean, p.min, p.max, p.runs))
        .collect();
    assert_eq!(
        rows,
        vec![
            (0.0, 3.0, 1.0, 5.0, 2),
            // "a" still holds its value from x = 0.
            (5.0, 4.0, 1.0, 7.0, 2),
            (10.0, 5.0, 3.0, 7.0, 2),
            // "a" ended at x = 10 and no longer counts.
            (15.0, 7.0, 7.0, 7.0, 1),
            (20.0, 9.0, 9.0, 9.0, 1),
        ]
    );
}

#[test]
fn plot_group_resampling_leaves_out_grid_points_no_run_covers() {
    let early = single("early", &[(0.0, 1.0), (10.0, 1.0)]);
    let late = single("late", &[(20.0, 2.0), (30.0, 2.0)]);
    let empty = single("empty", &[]);
    let xs: Vec<f64> = resample_group(&[early, late, empty], 7)
        .iter()
        .map(|p| p.x)
        .collect();
    assert_eq!(xs, vec![0.0, 5.0, 10.0, 20.0, 25.0, 30.0]);
}

#[test]
fn plot_group_resampling_of_a_single_x_or_no_points() {
    let stats = resample_group(
        &[single("a", &[(7.0, 2.0)]), single("b", &[(7.0, 4.0)])],
        200,
    );
    assert_eq!(stats.len(), 1);
    assert_eq!((stats[0].x, stats[0].mean, stats[0].runs), (7.0, 3.0, 2));
    assert!(resample_group(&[single("a", &[])], 200).is_empty());
    assert!(resample_group(&[], 200).is_empty());
}

#[test]
fn plot_glob_expands_wildcards_in_any_component() {
    let dir = scratch_dir("glob");
    for run in ["dtsil-2", "dtsil-1", "ppo-1", ".dtsil-hidden"] {
        fs::create_dir_all(dir.join(run)).unwrap();
        fs::write(dir.join(run).join("metrics.jsonl"), "").unwrap();
    }
    let pattern = format!("{}/dtsil-*/metrics.jsonl", dir.display());
    assert_eq!(
        expand_glob(&pattern).unwrap(),
        vec![
            dir.join("dtsil-1/metrics.jsonl"),
            dir.join("dtsil-2/metrics.jsonl")
        ]
    );
    let last_component = format!("{}/ppo-?/*.jsonl", dir.display());
    assert_eq!(
        expand_glob(&last_component).unwrap(),
        vec![dir.join("ppo-1/metrics.jsonl")]
    );
    // As in a shell, a wildcard does not match a leading '.'.
    let all = format!("{}/*/metrics.jsonl", dir.display());
    assert_eq!(expand_glob(&all).unwrap().len(), 3);

    let none = format!("{}/sil-*/metrics.jsonl", dir.display());
    let error = expand_glob(&none).unwrap_err().to_string();
    assert_eq!(error, format!("no files match {none}"));
    let broken = format!("{}/[dtsil/metrics.jsonl", dir.display());
    let error = expand_glob(&broken).unwrap_err().to_string();
    assert!(error.starts_with("bad file pattern"), "{error}");
    // Without wildcards the path is kept, so reading it reports the real problem.
    assert_eq!(
        expand_glob("missing.jsonl").unwrap(),
        vec![PathBuf::from("missing.jsonl")]
    );
}

fn panel(curves: Vec<Curve>) -> Panel {
    Panel {
        title: "Average reward (last 40 episodes)".to_string(),
        y_label: "reward".to_string(),
        curves,
    }
}

/// Whether `p` shows `colour`: the picture is drawn larger and scaled down, so only the middle
/// of a line keeps its colour exactly and its edges blend with what lies beside it.
fn shows(p: Rgb<u8>, colour: Rgb<u8>) -> bool {
    (0..3).all(|i| p.0[i].abs_diff(colour.0[i]) <= 24)
}

fn count(image: &RgbImage, colour: Rgb<u8>) -> usize {
    image.pixels().filter(|&&p| shows(p, colour)).count()
}

/// Pixels of text or axes: grey and darker than the grid, unlike the palette's colours.
fn is_ink(p: Rgb<u8>) -> bool {
    let [r, g, b] = p.0.map(i32::from);
    r.max(g).max(b) < 200 && (r - g).abs() < 12 && (g - b).abs() < 12
}

/// How many pixels of `image` in columns `xs` and rows `ys` satisfy `test`.
fn count_in(
    image: &RgbImage,
    xs: std::ops::Range<u32>,
    ys: std::ops::Range<u32>,
    test: impl Fn(Rgb<u8>) -> bool,
) -> usize {
    ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
        .filter(|&(x, y)| test(*image.get_pixel(x, y)))
        .count()
}

/// The colour a band of curve `index` has over the white background, give or take rounding.
fn is_band(p: Rgb<u8>, index: usize) -> bool {
    let curve = curve_colour(index);
    (0..3).all(|i| {
        let expected = 255.0 * (1.0 - BAND_ALPHA) + f64::from(curve.0[i]) * BAND_ALPHA;
        (f64::from(p.0[i]) - expected).abs() <= 2.0
    })
}

#[test]
fn plot_render_sizes_the_grid_from_panels_columns_and_title() {
    let one = || panel(vec![Curve::Single(single("a", &[(0.0, 0.0), (1e6, 1.0)]))]);
    let image = plot::render(&[one(), one(), one()], 2, "Key-Door-Treasure").unwrap();
    assert_eq!(
        image.dimensions(),
        (2 * PANEL_WIDTH, TITLE_HEIGHT + 2 * PANEL_HEIGHT)
    );

    let untitled = plot::render(&[one()], 4, "").unwrap();
    assert_eq!(untitled.dimensions(), (PANEL_WIDTH, PANEL_HEIGHT));

    let nothing = plot::render(&[], 2, "").unwrap();
    assert_eq!(nothing.dimensions(), (PANEL_WIDTH, PANEL_HEIGHT));
}

#[test]
fn plot_render_draws_every_curve_in_its_palette_colour() {
    let curves: Vec<Curve> = (0..4)
        .map(|i| {
            let y = i as f64;
            Curve::Single(single(
                &format!("run {i}"),
                &[(0.0, y), (1e6, y + 0.5), (2e6, y + 2.0)],
            ))
        })
        .collect();
    let image = plot::render(&[panel(curves)], 1, "").unwrap();
    for i in 0..4 {
        // Far more than the legend swatch alone (22 × 3 pixels).
        let pixels = count(&image, curve_colour(i));
        assert!(pixels > 300, "curve {i} missing: {pixels} pixels");
    }
    assert_ne!(curve_colour(0), curve_colour(1));
}

#[test]
fn plot_render_draws_a_group_as_mean_line_over_a_lighter_band() {
    // Seeds 4 apart: the band runs from 0..4 up to 4..8 and the mean through its middle.
    let seeds = vec![
        single("s0", &[(0.0, 0.0), (1e6, 2.0), (2e6, 4.0)]),
        single("s1", &[(0.0, 4.0), (1e6, 6.0), (2e6, 8.0)]),
    ];
    let group = Curve::Group {
        label: "dtsil".to_string(),
        runs: seeds,
    };
    let image = plot::render(&[panel(vec![group])], 1, "").unwrap();
    // Across the middle of the plot, top to bottom: band, the mean line, band again.
    let column = PANEL_WIDTH / 2 + 20;
    let rows = |test: &dyn Fn(Rgb<u8>) -> bool| -> Vec<u32> {
        (0..PANEL_HEIGHT)
            .filter(|&y| test(*image.get_pixel(column, y)))
            .collect()
    };
    let line = rows(&|p| shows(p, curve_colour(0)));
    let band = rows(&|p| is_band(p, 0));
    assert!(!line.is_empty(), "no mean line in column {column}");
    let (line_top, line_bottom) = (line[0], line[line.len() - 1]);
    let above = band.iter().filter(|&&y| y < line_top).count();
    let below = band.iter().filter(|&&y| y > line_bottom).count();
    // A band of 4 reward units is over a third of the plot's height, about 100 pixels.
    assert!(
        above > 30 && below > 30,
        "band above {above}, below {below}"
    );
    let lightness = |p: Rgb<u8>| p.0.iter().map(|&c| u32::from(c)).sum::<u32>();
    let band_pixel = *image.get_pixel(column, band[0]);
    assert!(lightness(band_pixel) > lightness(curve_colour(0)) + 100);
}

#[test]
fn plot_render_labels_title_ticks_and_axes_in_the_embedded_font() {
    let curve = Curve::Single(single("a", &[(0.0, 0.0), (4.6e6, 8.0)]));
    let image = plot::render(&[panel(vec![curve])], 1, "Key-Door-Treasure").unwrap();
    let (width, height) = image.dimensions();
    // The figure title, centred in its bar.
    let title: Vec<u32> = (0..TITLE_HEIGHT)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .filter(|&(x, y)| is_ink(*image.get_pixel(x, y)))
        .map(|(x, _)| x)
        .collect();
    assert!(title.len() > 200, "title has {} pixels", title.len());
    let centre = (title.iter().min().unwrap() + title.iter().max().unwrap()) / 2;
    assert!(centre.abs_diff(width / 2) < 10, "title centred at {centre}");
    // Left of the plot: the axis name, then the tick labels; under it: tick labels, then the
    // axis name.
    let rows = TITLE_HEIGHT + 60..height - 60;
    let y_name = count_in(&image, 0..30, rows.clone(), is_ink);
    let y_ticks = count_in(&image, 30..62, rows, is_ink);
    let columns = 100..width - 40;
    let x_ticks = count_in(&image, columns.clone(), height - 54..height - 36, is_ink);
    let x_name = count_in(&image, columns, height - 32..height, is_ink);
    eprintln!("{y_name} {y_ticks} {x_ticks} {x_name}");
    for (what, pixels) in [
        ("y axis name", y_name),
        ("y tick labels", y_ticks),
        ("x tick labels", x_ticks),
        ("x axis name", x_name),
    ] {
        assert!(pixels > 40, "{what}: {pixels} pixels of text");
    }
}

#[test]
fn plot_render_puts_the_legend_where_the_curves_leave_room() {
    // Text inside the plot area (right of the y labels, above the x labels) is the legend's.
    let legend_side = |points: &[(f64, f64)]| {
        let curve = Curve::Single(single("a run with a long label", points));
        let image = plot::render(&[panel(vec![curve])], 1, "").unwrap();
        let half = PANEL_HEIGHT / 2;
        let left = count_in(&image, 80..PANEL_WIDTH / 2, 40..half, is_ink);
        let right = count_in(&image, PANEL_WIDTH / 2..PANEL_WIDTH - 30, 40..half, is_ink);
        assert!(left.max(right) > 100, "no legend text: {left} / {right}");
        if left > right { "left" } else { "right" }
    };
    let rising = [(0.0, 0.0), (1e6, 1.0), (2e6, 8.0)];
    let falling = [(0.0, 8.0), (1e6, 1.0), (2e6, 0.0)];
    assert_eq!(legend_side(&rising), "left");
    assert_eq!(legend_side(&falling), "right");
}

#[test]
fn plot_render_copes_with_panels_without_data() {
    let empty = panel(vec![Curve::Group {
        label: "dtsil".to_string(),
        runs: vec![single("s0", &[])],
    }]);
    let image = plot::render(&[empty, panel(Vec::new())], 2, "t").unwrap();
    assert_eq!(
        image.dimensions(),
        (2 * PANEL_WIDTH, TITLE_HEIGHT + PANEL_HEIGHT)
    );
    // Only the legend swatch (22 × 12 pixels) is band-coloured: no band drawn.
    let band = image.pixels().filter(|&&p| is_band(p, 0)).count();
    assert!(band <= 22 * 12, "{band} band pixels");
    // "no data" is written across the middle of each plot.
    let middle = TITLE_HEIGHT + PANEL_HEIGHT / 2;
    for panel in 0..2 {
        let x = panel * PANEL_WIDTH;
        let note = count_in(&image, x + 200..x + 440, middle - 30..middle + 10, is_ink);
        assert!(note > 200, "panel {panel}: no note ({note} pixels)");
    }
}

#[test]
fn plot_save_png_writes_a_readable_png() {
    let dir = scratch_dir("save");
    let path = dir.join("curves.png");
    let p = panel(vec![Curve::Single(single("a", &[(0.0, 0.0), (1.0, 1.0)]))]);
    plot::save_png(&[p.clone(), p], 2, "title", &path).unwrap();
    let image = image::open(&path).unwrap().to_rgb8();
    assert_eq!(
        image.dimensions(),
        (2 * PANEL_WIDTH, TITLE_HEIGHT + PANEL_HEIGHT)
    );

    let error = plot::save_png(&[], 1, "", dir.join("no/such/dir/x.png")).unwrap_err();
    assert!(matches!(error, Error::WritePng { .. }), "{error}");
    assert!(error.to_string().starts_with("cannot write"), "{error}");
}
