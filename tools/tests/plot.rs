//! Behaviour of `tools::plot`: metrics reading, series extraction, group resampling, ticks,
//! glob expansion and rendering.

use std::fs;
use std::path::PathBuf;

use image::{Rgb, RgbImage};
use serde_json::json;
use tools::plot::{
    self, Curve, PANEL_HEIGHT, PANEL_WIDTH, Panel, Series, TITLE_HEIGHT, band_colour, curve_colour,
    expand_glob, format_tick, nice_step, nice_ticks, read_metrics, resample_group, series,
};

/// A fresh, empty directory for one test.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dtsil-plot-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn count(image: &RgbImage, colour: Rgb<u8>) -> usize {
    image.pixels().filter(|&&p| p == colour).count()
}

fn single(label: &str, points: &[(f64, f64)]) -> Series {
    Series {
        label: label.to_string(),
        points: points.to_vec(),
    }
}

#[test]
fn plot_read_metrics_parses_lines_and_skips_blank_ones() {
    let dir = scratch_dir("read");
    let path = dir.join("metrics.jsonl");
    fs::write(
        &path,
        "{\"env_steps\": 1}\n\n  \n{\"env_steps\": 2, \"x\": null}\n",
    )
    .unwrap();
    let rows = read_metrics(&path).unwrap();
    assert_eq!(
        rows,
        vec![json!({"env_steps": 1}), json!({"env_steps": 2, "x": null})]
    );
}

#[test]
fn plot_read_metrics_names_file_and_line_of_a_bad_line() {
    let dir = scratch_dir("bad-line");
    let path = dir.join("metrics.jsonl");
    fs::write(
        &path,
        "{\"env_steps\": 1}\n\n{\"env_steps\": oops}\n{\"env_steps\": 3}\n",
    )
    .unwrap();
    let error = read_metrics(&path).unwrap_err();
    assert!(error.contains(&format!("{}:3:", path.display())), "{error}");
    assert!(!error.contains('\n'), "{error}");
}

#[test]
fn plot_read_metrics_skips_only_an_unterminated_last_line() {
    let dir = scratch_dir("partial");
    let path = dir.join("metrics.jsonl");
    fs::write(&path, "{\"env_steps\": 1}\n{\"env_ste").unwrap();
    assert_eq!(read_metrics(&path).unwrap(), vec![json!({"env_steps": 1})]);

    fs::write(&path, "{\"env_steps\": 1}\n{\"env_ste\n").unwrap();
    assert!(read_metrics(&path).unwrap_err().contains(":2:"));
}

#[test]
fn plot_read_metrics_reports_a_missing_file() {
    let error = read_metrics("/nonexistent/metrics.jsonl").unwrap_err();
    assert!(
        error.starts_with("cannot read /nonexistent/metrics.jsonl"),
        "{error}"
    );
}

#[test]
fn plot_series_skips_nulls_and_rows_without_the_fields_and_sorts_by_x() {
    let rows = vec![
        json!({"env_steps": 300, "best_return": 2.0}),
        json!({"env_steps": 100, "best_return": 1}),
        json!({"env_steps": 200, "best_return": null}),
        json!({"event": "checkpoint", "best_return": 9}),
        json!({"env_steps": null, "best_return": 9}),
        json!({"env_steps": 400}),
        json!({"env_steps": 500, "best_return": "n/a"}),
        json!([1, 2]),
        json!({"env_steps": 50, "best_return": -1.5}),
    ];
    let s = series(&rows, "env_steps", "best_return", "run");
    assert_eq!(s.label, "run");
    assert_eq!(s.points, vec![(50.0, -1.5), (100.0, 1.0), (300.0, 2.0)]);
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
fn plot_ticks_are_round_numbers_with_engineering_labels() {
    assert_eq!(nice_step(4.6e6, 6), 1e6);
    assert_eq!(nice_step(0.95, 5), 0.2);
    assert_eq!(nice_step(11.0, 5), 2.5);
    assert_eq!(nice_ticks(0.0, 4.6e6, 1e6), vec![0.0, 1e6, 2e6, 3e6, 4e6]);
    assert_eq!(nice_ticks(0.1, 0.7, 0.2), vec![0.2, 0.4, 0.6]);
    assert_eq!(format_tick(1.5e6, 5e5), "1.5M");
    assert_eq!(format_tick(2e6, 5e5), "2M");
    assert_eq!(format_tick(500_000.0, 5e5), "500k");
    assert_eq!(format_tick(0.0, 5e5), "0");
    assert_eq!(format_tick(0.25, 0.25), "0.25");
    assert_eq!(format_tick(-2.0, 2.0), "-2");
    assert_eq!(format_tick(3e9, 1e9), "3G");
}

#[test]
fn plot_glob_expands_wildcards_in_any_component() {
    let dir = scratch_dir("glob");
    for run in ["dtsil-2", "dtsil-1", "ppo-1"] {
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
    let last_component = format!("{}/ppo-1/*.jsonl", dir.display());
    assert_eq!(
        expand_glob(&last_component).unwrap(),
        vec![dir.join("ppo-1/metrics.jsonl")]
    );
    let none = format!("{}/sil-*/metrics.jsonl", dir.display());
    assert!(expand_glob(&none).unwrap_err().contains("no files match"));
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

#[test]
fn plot_render_sizes_the_grid_from_panels_columns_and_title() {
    let one = || panel(vec![Curve::Single(single("a", &[(0.0, 0.0), (1e6, 1.0)]))]);
    let image = plot::render(&[one(), one(), one()], 2, "Key-Door-Treasure");
    assert_eq!(
        image.dimensions(),
        (2 * PANEL_WIDTH, TITLE_HEIGHT + 2 * PANEL_HEIGHT)
    );

    let untitled = plot::render(&[one()], 4, "");
    assert_eq!(untitled.dimensions(), (PANEL_WIDTH, PANEL_HEIGHT));

    let nothing = plot::render(&[], 2, "");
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
    let image = plot::render(&[panel(curves)], 1, "");
    for i in 0..4 {
        // Far more than the legend swatch alone (24 × 3 pixels).
        assert!(count(&image, curve_colour(i)) > 300, "curve {i} missing");
    }
    assert_ne!(curve_colour(0), curve_colour(1));
}

#[test]
fn plot_render_draws_a_group_as_mean_line_over_a_band() {
    let seeds = vec![
        single("s0", &[(0.0, 0.0), (1e6, 2.0), (2e6, 4.0)]),
        single("s1", &[(0.0, 4.0), (1e6, 6.0), (2e6, 8.0)]),
    ];
    let group = Curve::Group {
        label: "dtsil".to_string(),
        runs: seeds,
    };
    let other = Curve::Single(single("ppo", &[(0.0, 1.0), (2e6, 1.0)]));
    let image = plot::render(&[panel(vec![group, other])], 1, "");
    // The band spans a quarter to a half of the plot height over its whole width.
    assert!(count(&image, band_colour(0)) > 20_000);
    assert!(count(&image, curve_colour(0)) > 300);
    assert!(count(&image, curve_colour(1)) > 300);
    assert_ne!(band_colour(0), curve_colour(0));
}

#[test]
fn plot_render_copes_with_panels_without_data() {
    let empty = panel(vec![Curve::Group {
        label: "dtsil".to_string(),
        runs: vec![single("s0", &[])],
    }]);
    let image = plot::render(&[empty, panel(Vec::new())], 2, "t");
    assert_eq!(
        image.dimensions(),
        (2 * PANEL_WIDTH, TITLE_HEIGHT + PANEL_HEIGHT)
    );
    // Only the legend swatch (24 × 10 pixels less its line) is band-coloured: no band drawn.
    assert!(count(&image, band_colour(0)) <= 24 * 10);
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
    assert!(error.starts_with("cannot write"), "{error}");
}
