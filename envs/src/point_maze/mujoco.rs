//! The point mass in MuJoCo (feature `mujoco`, mujoco-rs on MuJoCo 3.17.0): the model is
//! generated from the map — walls as 2 × 2 boxes, each door a box on a mocap body that is
//! lifted away when it opens, keys and the treasure visual only, the agent a frictionless
//! sphere on two slide joints driven by velocity actuators.
//!
//! The setting POINT_MAZES.md measured against the reference kinematics: mass 1, no gravity,
//! Euler, timestep 0.01 s, 10 physics steps per agent step, kv = 100, so kv·dt/m = 1 and the
//! velocity reaches its target within one physics step.

use super::{Colour, Maze, MazeCell, Motion};
use mujoco_rs::prelude::{MjData, MjModel};
use std::fmt::Write;
use std::sync::Arc;

pub const TIMESTEP: f64 = 0.01;
pub const PHYSICS_STEPS_PER_AGENT_STEP: usize = 10;
pub const VELOCITY_GAIN: f64 = 100.0;
/// Where an open door's box goes: far above the plane the agent moves in.
const OPEN_DOOR_HEIGHT: f64 = 1000.0;

/// The MJCF model of `maze`.
pub fn model_xml(maze: &Maze) -> String {
    let p = &maze.params;
    let half = p.cell / 2.0;
    let centre = |c: usize, r: usize| {
        let [x0, y0, ..] = maze.square(c, r);
        (x0 + half, y0 + half)
    };
    let mut walls = String::new();
    let mut doors = String::new();
    let mut marks = String::new();
    for r in 0..maze.height {
        for c in 0..maze.width {
            let (x, y) = centre(c, r);
            let rgba = |colour: Colour| match colour {
                Colour::Blue => "0.2 0.3 0.9 1",
                Colour::Green => "0.2 0.7 0.3 1",
            };
            match maze.cell(c, r) {
                MazeCell::Wall => {
                    let _ = writeln!(
                        walls,
                        r#"    <geom name="wall-{c}-{r}" type="box" pos="{x} {y} 0" size="{half} {half} {half}"/>"#
                    );
                }
                MazeCell::Door(colour) => {
                    let _ = writeln!(
                        doors,
                        r#"    <body name="door-{c}-{r}" mocap="true" pos="{x} {y} 0"><geom type="box" size="{half} {half} {half}" rgba="{}"/></body>"#,
                        rgba(colour)
                    );
                }
                MazeCell::Key(colour) => {
                    let _ = writeln!(
                        marks,
                        r#"    <geom name="key-{c}-{r}" type="box" pos="{x} {y} 0" size="0.3 0.3 0.05" contype="0" conaffinity="0" rgba="{}"/>"#,
                        rgba(colour)
                    );
                }
                MazeCell::Treasure => {
                    let _ = writeln!(
                        marks,
                        r#"    <geom name="treasure" type="box" pos="{x} {y} 0" size="0.4 0.4 0.05" contype="0" conaffinity="0" rgba="0.9 0.8 0.1 1"/>"#
                    );
                }
                MazeCell::Floor => {}
            }
        }
    }
    let radius = p.radius;
    format!(
        r#"<mujoco model="point-maze">
  <option timestep="{TIMESTEP}" gravity="0 0 0" integrator="Euler"/>
  <default><geom condim="1" friction="0 0 0" rgba="0.35 0.35 0.35 1"/></default>
  <worldbody>
{walls}{doors}{marks}    <body name="agent">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom name="agent" type="sphere" size="{radius}" mass="1" rgba="0.5 0.5 0.5 1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="{VELOCITY_GAIN}"/>
    <velocity name="vy" joint="y" kv="{VELOCITY_GAIN}"/>
  </actuator>
</mujoco>
"#
    )
}

/// The agent's motion simulated by MuJoCo.
pub struct Physics {
    data: MjData<Arc<MjModel>>,
    /// Actuator target velocity per unit of action: speed per agent step over its duration.
    velocity_per_action: f64,
}

impl Physics {
    pub fn new(maze: &Maze) -> Result<Physics, String> {
        let xml = model_xml(maze);
        let model = MjModel::from_xml_string(&xml)
            .map_err(|e| format!("MuJoCo rejected the point-maze model: {e}"))?;
        let data = MjData::new(Arc::new(model));
        let agent_step = TIMESTEP * PHYSICS_STEPS_PER_AGENT_STEP as f64;
        Ok(Physics {
            data,
            velocity_per_action: maze.params.speed / agent_step,
        })
    }
}

impl Motion for Physics {
    fn place(&mut self, centre: [f64; 2]) {
        // Resetting puts every mocap body (door) back where the model has it: closed.
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(&centre);
        self.data.forward();
    }

    fn advance(&mut self, action: [f64; 2]) -> [f64; 2] {
        let target = action.map(|a| a * self.velocity_per_action);
        self.data.ctrl_mut().copy_from_slice(&target);
        for _ in 0..PHYSICS_STEPS_PER_AGENT_STEP {
            self.data.step();
        }
        let q = self.data.qpos();
        [q[0], q[1]]
    }

    fn open_door(&mut self, door: usize) {
        self.data.mocap_pos_mut()[door][2] = OPEN_DOOR_HEIGHT;
    }
}
