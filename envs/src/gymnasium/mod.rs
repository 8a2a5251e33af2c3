//! Any Gymnasium environment as a domain: the user's env, stepped through the Gymnasium API
//! in the actor's own Python interpreter ([`python`], feature `gymnasium`), and the user's
//! function that gives its abstract state e_t (§3.1) as a tuple of small integers, to which
//! the return so far is appended as for the grid domains.
//!
//! [`GymDomain`] is what the learner, the buffer and the plots see of it, with no Python:
//! the embedding's fields and sizes as `[env.gymnasium]` declares them
//! ([`protocol::gymnasium::GymnasiumSpec`]), the features the policy reads, a grid to draw
//! on from the fields named `x` and `y`.

#[cfg(feature = "gymnasium")]
pub mod python;

use crate::render::{Canvas, Tile};
use crate::{ActionSpace, Domain};
use protocol::Embedding;
use protocol::gymnasium::GymnasiumSpec;

pub use protocol::gymnasium::NAME;

/// Fields of at most this many values are also fed to the policy one-hot, as the grid
/// domains' x and y are: a scaled integer alone moves the input by 1/size per value, too
/// little for the policy to tell neighbouring cells apart.
const ONE_HOT_MAX: u32 = 64;

/// A Gymnasium env as declared, without the env.
#[derive(Debug, Clone)]
pub struct GymDomain {
    spec: GymnasiumSpec,
    /// `spec.fields` and `return_so_far`, for [`Domain::embedding_fields`]'s `'static`
    /// names: leaked once per domain made, a few bytes in each process.
    fields: &'static [&'static str],
    /// The fields that place the agent in pictures: `x` and `y`, else the first two.
    grid: (usize, Option<usize>),
}

impl GymDomain {
    /// The domain `spec` declares; `Err` says what is wrong with the spec.
    pub fn new(spec: &GymnasiumSpec) -> Result<Self, String> {
        if let Some(problem) = spec.problem() {
            return Err(problem);
        }
        let names: Vec<&'static str> = spec
            .fields
            .iter()
            .map(|f| &*Box::leak(f.clone().into_boxed_str()))
            .chain(["return_so_far"])
            .collect();
        let position = |name: &str| spec.fields.iter().position(|f| f == name);
        let grid = match (position("x"), position("y")) {
            (Some(x), y) => (x, y),
            (None, _) => (0, (spec.fields.len() > 1).then_some(1)),
        };
        Ok(Self {
            spec: spec.clone(),
            fields: Box::leak(names.into_boxed_slice()),
            grid,
        })
    }

    pub fn spec(&self) -> &GymnasiumSpec {
        &self.spec
    }

    /// e_t from the user's fields and the return so far; `Err` names the field that lies
    /// outside its declared size.
    pub fn embedding(&self, fields: &[i64], return_so_far: f64) -> Result<Embedding, String> {
        if fields.len() != self.spec.fields.len() {
            return Err(format!(
                "returned {} integers where env.gymnasium.fields declares {} ({})",
                fields.len(),
                self.spec.fields.len(),
                self.spec.fields.join(", ")
            ));
        }
        let mut values = Vec::with_capacity(fields.len() + 1);
        for ((&v, &size), name) in fields.iter().zip(&self.spec.sizes).zip(&self.spec.fields) {
            if !(0..i64::from(size)).contains(&v) {
                return Err(format!(
                    "returned {name} = {v}, outside 0..{size}; raise its size in env.gymnasium.sizes"
                ));
            }
            values.push(v as i32);
        }
        values.push(self.return_level(return_so_far));
        Ok(Embedding::new(&values).expect("GymnasiumSpec::problem bounds the field count"))
    }

    /// The return so far as e_t keys it: times `return_scale`, to the nearest integer.
    pub fn return_level(&self, return_so_far: f64) -> i32 {
        let level = (return_so_far * self.spec.return_scale).round();
        level.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }

    fn one_hot(&self) -> impl Iterator<Item = usize> + '_ {
        self.spec
            .sizes
            .iter()
            .map(|&s| if s <= ONE_HOT_MAX { s as usize } else { 0 })
    }
}

impl Domain for GymDomain {
    fn name(&self) -> &'static str {
        NAME
    }

    fn action_space(&self) -> ActionSpace {
        ActionSpace::Discrete {
            n: self.spec.actions,
        }
    }

    fn embedding_fields(&self) -> &'static [&'static str] {
        self.fields
    }

    /// Each field scaled to 0..1 by its size, the return so far scaled by `max_return`,
    /// then each field of at most 64 values once more one-hot.
    fn feature_dim(&self) -> usize {
        self.spec.fields.len() + 1 + self.one_hot().sum::<usize>()
    }

    fn features(&self, embedding: &Embedding, out: &mut [f32]) {
        assert_eq!(
            out.len(),
            self.feature_dim(),
            "features: wrong output length"
        );
        out.fill(0.0);
        let values = embedding.values();
        if values.len() != self.spec.fields.len() + 1 {
            return;
        }
        let n = self.spec.fields.len();
        for (i, (&v, &size)) in values.iter().zip(&self.spec.sizes).enumerate() {
            out[i] = v as f32 / (size.max(2) - 1) as f32;
        }
        let scale = self.spec.return_scale * self.spec.max_return;
        out[n] = (f64::from(values[n]) / scale) as f32;
        let mut at = n + 1;
        for (&v, width) in values.iter().zip(self.one_hot()) {
            if width > 0 && (0..width as i32).contains(&v) {
                out[at + v as usize] = 1.0;
            }
            at += width;
        }
    }

    fn time_limit(&self) -> usize {
        self.spec.time_limit
    }

    fn canvas(&self) -> &dyn Canvas {
        self
    }
}

/// The agent's cell on a floor as wide and tall as the grid fields' sizes: the walls are
/// the user's env's, which the declaration does not know.
impl Canvas for GymDomain {
    fn size(&self) -> (usize, usize) {
        let (x, y) = self.grid;
        let height = y.map_or(1, |y| self.spec.sizes[y] as usize);
        (self.spec.sizes[x] as usize, height)
    }

    fn tile(&self, _x: usize, _y: usize) -> Tile {
        Tile::Floor
    }

    fn locate(&self, embedding: &Embedding) -> Option<(usize, usize)> {
        let values = embedding.values();
        let (x, y) = self.grid;
        let x = usize::try_from(*values.get(x)?).ok()?;
        let y = match y {
            Some(y) => usize::try_from(*values.get(y)?).ok()?,
            None => 0,
        };
        let (w, h) = self.size();
        (x < w && y < h).then_some((x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::gymnasium::Layout;

    fn spec() -> GymnasiumSpec {
        GymnasiumSpec {
            id: None,
            factory: Some("m:make".into()),
            kwargs: Default::default(),
            embedding: "m:embedding".into(),
            fields: vec!["carrying".into(), "x".into(), "y".into(), "far".into()],
            sizes: vec![3, 5, 4, 100],
            actions: 4,
            time_limit: 50,
            max_return: 2.0,
            return_scale: 10.0,
            layout: Layout::Fixed,
            layout_seed: 0,
            warmup: 0,
            python_path: vec![],
            venv: None,
        }
    }

    #[test]
    fn the_embedding_is_the_fields_and_the_scaled_return() {
        let domain = GymDomain::new(&spec()).unwrap();
        let e = domain.embedding(&[2, 4, 0, 99], 0.86).unwrap();
        assert_eq!(e.values(), &[2, 4, 0, 99, 9]);
        assert_eq!(
            domain.embedding_fields(),
            &["carrying", "x", "y", "far", "return_so_far"]
        );
        let outside = domain.embedding(&[2, 5, 0, 0], 0.0).unwrap_err();
        assert!(outside.contains("x = 5, outside 0..5"), "{outside}");
        let short = domain.embedding(&[2, 4], 0.0).unwrap_err();
        assert!(short.contains("returned 2 integers"), "{short}");
    }

    #[test]
    fn features_scale_each_field_and_one_hot_the_small_ones() {
        let domain = GymDomain::new(&spec()).unwrap();
        // 4 scaled + the return + one-hot 3 + 5 + 4 (`far` has 100 values: scaled only).
        assert_eq!(domain.feature_dim(), 4 + 1 + 3 + 5 + 4);
        let mut out = vec![0.0; domain.feature_dim()];
        domain.features(&domain.embedding(&[1, 4, 3, 33], 1.0).unwrap(), &mut out);
        let expected = [
            0.5,
            1.0,
            1.0,
            1.0 / 3.0,
            0.5, // scaled, return 10 / (10 · 2)
            0.0,
            1.0,
            0.0, // carrying = 1
            0.0,
            0.0,
            0.0,
            0.0,
            1.0, // x = 4
            0.0,
            0.0,
            0.0,
            1.0, // y = 3
        ];
        for (got, want) in out.iter().zip(expected) {
            assert!((got - want).abs() < 1e-6, "{out:?}");
        }
    }

    #[test]
    fn pictures_place_the_agent_by_its_x_and_y_fields() {
        let domain = GymDomain::new(&spec()).unwrap();
        assert_eq!(Canvas::size(&domain), (5, 4));
        let e = domain.embedding(&[0, 2, 3, 0], 0.0).unwrap();
        assert_eq!(domain.locate(&e), Some((2, 3)));
        let mut bad = spec();
        bad.actions = 0;
        assert!(GymDomain::new(&bad).unwrap_err().contains("actions"));
    }
}
