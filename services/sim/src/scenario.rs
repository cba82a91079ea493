//! Scenario files (docs/scenarios.md): the TOML schema, its validation, the two CrowdNav generators and the
//! shipped scenarios built into the binary.
//!
//! Parsing is strict: an unknown key is an error that names it, and every error names the file.
//! Optional keys take the defaults documented on each field.

use crate::crowd::{Behavior, CrowdModelKind};
use crate::geometry::Vec2;
use crate::obstacles::{ObstacleSet, Polygon};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The scenario files shipped in `configs/scenarios/`, built in so their names work anywhere.
pub const SHIPPED: [(&str, &str); 8] = [
    ("circle_crossing", include_str!("../../../configs/scenarios/circle_crossing.toml")),
    ("crowdnav_circle", include_str!("../../../configs/scenarios/crowdnav_circle.toml")),
    ("square_crossing", include_str!("../../../configs/scenarios/square_crossing.toml")),
    ("paper_s1", include_str!("../../../configs/scenarios/paper_s1.toml")),
    ("paper_s2", include_str!("../../../configs/scenarios/paper_s2.toml")),
    ("paper_s3", include_str!("../../../configs/scenarios/paper_s3.toml")),
    ("paper_s4", include_str!("../../../configs/scenarios/paper_s4.toml")),
    ("iarl_reference", include_str!("../../../configs/scenarios/iarl_reference.toml")),
];

/// What went wrong reading a scenario. Every variant names its source (a file or a name).
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    // Not `source`: the message already holds it, and an error chain would print it twice.
    #[error("cannot read scenario file {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{source_name}: {message}")]
    Parse { source_name: String, message: String },
    #[error("{source_name}: `{key}` {problem}")]
    Invalid { source_name: String, key: String, problem: String },
    #[error("{source_name}: the generator could not place pedestrian {index} apart from the others after {attempts} attempts (`crowd.generator` is too crowded for its radius)")]
    Crowded { source_name: String, index: usize, attempts: usize },
}

/// Robot kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Kinematics {
    /// Differential drive: an action turns the heading, then drives straight.
    #[default]
    Unicycle,
    /// Moves in any direction (CrowdNav's holonomic robot).
    Holonomic,
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    pub start: [f64; 2],
    pub goal: [f64; 2],
    /// Initial heading (rad); default: facing the goal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
    /// Disc radius (m), default 0.3.
    #[serde(default = "default_radius")]
    pub radius: f64,
    /// Preferred (maximum) speed (m/s), default 1.0.
    #[serde(default = "default_v_pref")]
    pub v_pref: f64,
    /// `unicycle` (default) or `holonomic`.
    #[serde(default)]
    pub kinematics: Kinematics,
}

/// `[[crowd.humans]]`: one explicit pedestrian.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanSpec {
    pub start: [f64; 2],
    /// Destination; default: the start (required for `goal` walkers to go anywhere).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<[f64; 2]>,
    /// Disc radius (m), default 0.3.
    #[serde(default = "default_radius")]
    pub radius: f64,
    /// Preferred speed (m/s), default 1.0.
    #[serde(default = "default_v_pref")]
    pub v_pref: f64,
    /// `goal` (default), `static` or `loop`.
    #[serde(default)]
    pub behavior: Behavior,
    /// Required for `loop`, otherwise absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<[f64; 2]>>,
    /// Pedestrians with the same group id walk together.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<u32>,
}

/// Which CrowdNav generator places pedestrians.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GeneratorKind {
    /// Starts on a circle, goals at the antipodes.
    CircleCrossing,
    /// Starts on one side of a square, goals on the other.
    SquareCrossing,
}

/// `[crowd.generator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorSpec {
    pub kind: GeneratorKind,
    pub count: usize,
    /// Circle radius, or the square's width (m).
    pub radius: f64,
    /// Uniform noise on start and goal (m), default 0.5.
    #[serde(default = "default_spawn_noise")]
    pub spawn_noise: f64,
    /// Default 0.3.
    #[serde(default = "default_radius")]
    pub human_radius: f64,
    /// Default 1.0.
    #[serde(default = "default_v_pref")]
    pub human_v_pref: f64,
}

/// `[crowd]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CrowdSpec {
    /// `sfm` (default) or `orca`.
    #[serde(default)]
    pub model: CrowdModelKind,
    /// Whether pedestrians react to the robot; default false.
    #[serde(default)]
    pub robot_visible: bool,
    /// Std (m, m/s) of the Gaussian noise on observed pedestrian state; default 0.
    #[serde(default)]
    pub observation_noise: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub humans: Vec<HumanSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorSpec>,
}

/// `[[obstacles]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObstacleSpec {
    /// A wall from `from` to `to`, `thickness` wide (default 0.1 m).
    Segment {
        from: [f64; 2],
        to: [f64; 2],
        #[serde(default = "default_thickness")]
        thickness: f64,
    },
    /// A filled polygon.
    Polygon { points: Vec<[f64; 2]> },
}

/// `[map]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// Metres per grid cell, default 0.1.
    #[serde(default = "default_resolution")]
    pub resolution: f64,
    /// [[min_x, min_y], [max_x, max_y]].
    pub bounds: [[f64; 2]; 2],
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    pub name: String,
    /// Decision step Δt (s), default 0.25.
    #[serde(default = "default_time_step")]
    pub time_step: f64,
    /// Episode time limit (s).
    pub time_limit: f64,
    pub robot: RobotSpec,
    #[serde(default)]
    pub crowd: CrowdSpec,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSpec>,
    pub map: MapSpec,
}

fn default_radius() -> f64 {
    0.3
}
fn default_v_pref() -> f64 {
    1.0
}
fn default_spawn_noise() -> f64 {
    0.5
}
fn default_thickness() -> f64 {
    0.1
}
fn default_resolution() -> f64 {
    0.1
}
fn default_time_step() -> f64 {
    0.25
}

/// Limits that keep a scenario (perhaps sent over the network) from exhausting memory or time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioLimits {
    pub max_humans: usize,
    pub max_grid_cells: usize,
}

impl Default for ScenarioLimits {
    fn default() -> Self {
        Self { max_humans: 200, max_grid_cells: 4_000_000 }
    }
}

/// A pedestrian as placed for one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanPlacement {
    pub start: Vec2,
    pub goal: Vec2,
    pub radius: f64,
    pub v_pref: f64,
    pub behavior: Behavior,
    pub waypoints: Vec<Vec2>,
    pub group: Option<u32>,
}

/// A validated scenario: the spec plus its source name and its obstacles as polygons.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub spec: ScenarioSpec,
    /// File path or shipped name, for messages.
    pub source: String,
    pub obstacles: ObstacleSet,
}

fn v(p: [f64; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

impl Scenario {
    /// Resolves `name_or_path`: a shipped scenario's name, or a TOML file.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        Self::load_with(name_or_path, ScenarioLimits::default())
    }

    /// [`Scenario::load`] with explicit limits.
    pub fn load_with(name_or_path: &str, limits: ScenarioLimits) -> Result<Self, ScenarioError> {
        if let Some((_, text)) = SHIPPED.iter().find(|(n, _)| *n == name_or_path) {
            return Self::from_toml(text, name_or_path, limits);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
            return Err(ScenarioError::Io {
                path: name_or_path.to_string(),
                error: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("no such file, and not a shipped scenario ({})", names.join(", ")),
                ),
            });
        }
        let text = std::fs::read_to_string(path)
            .map_err(|error| ScenarioError::Io { path: name_or_path.to_string(), error })?;
        Self::from_toml(&text, name_or_path, limits)
    }

    /// Parses and validates TOML text; `source_name` is used in messages.
    pub fn from_toml(text: &str, source_name: &str, limits: ScenarioLimits) -> Result<Self, ScenarioError> {
        let spec: ScenarioSpec = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        Self::from_spec(spec, source_name, limits)
    }

    /// Validates a spec built in code (the procedural training generator builds them).
    pub fn from_spec(spec: ScenarioSpec, source_name: &str, limits: ScenarioLimits) -> Result<Self, ScenarioError> {
        let bad = |key: &str, problem: String| ScenarioError::Invalid {
            source_name: source_name.to_string(),
            key: key.to_string(),
            problem,
        };
        let finite2 = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(spec.time_step) || spec.time_step > 5.0 {
            return Err(bad("time_step", format!("must be in (0, 5] s, got {}", spec.time_step)));
        }
        if !positive(spec.time_limit) || spec.time_limit / spec.time_step > 1e6 {
            return Err(bad("time_limit", format!("must be > 0 s and at most 10^6 steps, got {}", spec.time_limit)));
        }
        let r = &spec.robot;
        if !finite2(&r.start) {
            return Err(bad("robot.start", "must be two finite numbers".into()));
        }
        if !finite2(&r.goal) {
            return Err(bad("robot.goal", "must be two finite numbers".into()));
        }
        if r.heading.is_some_and(|h| !h.is_finite()) {
            return Err(bad("robot.heading", "must be a finite angle in radians".into()));
        }
        if !positive(r.radius) || r.radius > 10.0 {
            return Err(bad("robot.radius", format!("must be in (0, 10] m, got {}", r.radius)));
        }
        if !positive(r.v_pref) || r.v_pref > 20.0 {
            return Err(bad("robot.v_pref", format!("must be in (0, 20] m/s, got {}", r.v_pref)));
        }
        let c = &spec.crowd;
        if !(c.observation_noise.is_finite() && c.observation_noise >= 0.0) {
            return Err(bad("crowd.observation_noise", format!("must be ≥ 0, got {}", c.observation_noise)));
        }
        for (i, h) in c.humans.iter().enumerate() {
            let key = |k: &str| format!("crowd.humans[{i}].{k}");
            if !finite2(&h.start) {
                return Err(bad(&key("start"), "must be two finite numbers".into()));
            }
            if h.goal.is_some_and(|g| !finite2(&g)) {
                return Err(bad(&key("goal"), "must be two finite numbers".into()));
            }
            if !positive(h.radius) || h.radius > 10.0 {
                return Err(bad(&key("radius"), format!("must be in (0, 10] m, got {}", h.radius)));
            }
            if !(h.v_pref.is_finite() && h.v_pref >= 0.0 && h.v_pref <= 20.0) {
                return Err(bad(&key("v_pref"), format!("must be in [0, 20] m/s, got {}", h.v_pref)));
            }
            match (h.behavior, &h.waypoints) {
                (Behavior::Loop, None) => {
                    return Err(bad(&key("waypoints"), "is required for behavior \"loop\"".into()))
                }
                (Behavior::Loop, Some(w)) if w.is_empty() || w.iter().any(|p| !finite2(p)) => {
                    return Err(bad(&key("waypoints"), "must be a non-empty list of [x, y]".into()))
                }
                (Behavior::Goal | Behavior::Static, Some(_)) => {
                    return Err(bad(&key("waypoints"), "is only allowed with behavior \"loop\"".into()))
                }
                _ => {}
            }
        }
        let mut count = c.humans.len();
        if let Some(g) = &c.generator {
            count += g.count;
            if !positive(g.radius) || g.radius > 1000.0 {
                return Err(bad("crowd.generator.radius", format!("must be in (0, 1000] m, got {}", g.radius)));
            }
            if !(g.spawn_noise.is_finite() && g.spawn_noise >= 0.0) {
                return Err(bad("crowd.generator.spawn_noise", format!("must be ≥ 0, got {}", g.spawn_noise)));
            }
            if !positive(g.human_radius) || g.human_radius > 10.0 {
                return Err(bad(
                    "crowd.generator.human_radius",
                    format!("must be in (0, 10] m, got {}", g.human_radius),
                ));
            }
            if !(g.human_v_pref.is_finite() && g.human_v_pref >= 0.0 && g.human_v_pref <= 20.0) {
                return Err(bad(
                    "crowd.generator.human_v_pref",
                    format!("must be in [0, 20] m/s, got {}", g.human_v_pref),
                ));
            }
        }
        if count > limits.max_humans {
            return Err(bad("crowd", format!("has {count} pedestrians; at most {} are allowed", limits.max_humans)));
        }
        let m = &spec.map;
        if !positive(m.resolution) {
            return Err(bad("map.resolution", format!("must be > 0 m, got {}", m.resolution)));
        }
        let [lo, hi] = m.bounds;
        if !finite2(&lo) || !finite2(&hi) || hi[0] <= lo[0] || hi[1] <= lo[1] {
            return Err(bad("map.bounds", "must be [[min_x, min_y], [max_x, max_y]] with max > min".into()));
        }
        let cells = ((hi[0] - lo[0]) / m.resolution).ceil() * ((hi[1] - lo[1]) / m.resolution).ceil();
        if cells > limits.max_grid_cells as f64 {
            return Err(bad(
                "map",
                format!(
                    "needs {cells:.0} grid cells; at most {} are allowed (raise map.resolution)",
                    limits.max_grid_cells
                ),
            ));
        }
        let mut polygons = Vec::new();
        for (i, o) in spec.obstacles.iter().enumerate() {
            let poly = match o {
                ObstacleSpec::Segment { from, to, thickness } => {
                    if !finite2(from) || !finite2(to) || !positive(*thickness) {
                        return Err(bad(&format!("obstacles[{i}]"), "needs finite from/to and thickness > 0".into()));
                    }
                    Polygon::from_segment(v(*from), v(*to), *thickness)
                }
                ObstacleSpec::Polygon { points } => {
                    if points.iter().any(|p| !finite2(p)) || points.len() > 10_000 {
                        return Err(bad(
                            &format!("obstacles[{i}].points"),
                            "must be at most 10000 finite [x, y]".into(),
                        ));
                    }
                    Polygon::new(points.iter().copied().map(v).collect())
                }
            };
            let poly = poly.ok_or_else(|| bad(&format!("obstacles[{i}]"), "has zero length or area".into()))?;
            polygons.push(poly);
        }
        Ok(Self { spec, source: source_name.to_string(), obstacles: ObstacleSet::new(polygons) })
    }

    /// The pedestrians of one episode: the explicit ones, then the generated ones drawn from
    /// `rng` (the scenario stream), kept apart from each other and from the robot's start and
    /// goal as CrowdNav does.
    pub fn place_humans(&self, rng: &mut impl Rng) -> Result<Vec<HumanPlacement>, ScenarioError> {
        let mut out: Vec<HumanPlacement> = self
            .spec
            .crowd
            .humans
            .iter()
            .map(|h| HumanPlacement {
                start: v(h.start),
                goal: v(h.goal.unwrap_or(h.start)),
                radius: h.radius,
                v_pref: h.v_pref,
                behavior: h.behavior,
                waypoints: h.waypoints.iter().flatten().copied().map(v).collect(),
                group: h.group,
            })
            .collect();
        let Some(g) = &self.spec.crowd.generator else { return Ok(out) };
        let robot = &self.spec.robot;
        let (rs, rg) = (v(robot.start), v(robot.goal));
        // CrowdNav keeps a discomfort distance of 0.2 m between spawn points.
        let gap = 0.2;
        const ATTEMPTS: usize = 1000;
        for index in 0..g.count {
            let mut placed = None;
            for _ in 0..ATTEMPTS {
                let (start, goal) = match g.kind {
                    GeneratorKind::CircleCrossing => {
                        let angle = rng.random_range(0.0..std::f64::consts::TAU);
                        let noise = Vec2::new(
                            rng.random_range(-1.0..=1.0) * g.spawn_noise,
                            rng.random_range(-1.0..=1.0) * g.spawn_noise,
                        );
                        let start = Vec2::new(angle.cos(), angle.sin()) * g.radius + noise;
                        (start, -start)
                    }
                    GeneratorKind::SquareCrossing => {
                        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                        let w = g.radius;
                        let start = Vec2::new(
                            rng.random_range(0.0..1.0) * w * 0.5 * sign,
                            (rng.random_range(0.0..1.0) - 0.5) * w,
                        );
                        let goal = Vec2::new(
                            rng.random_range(0.0..1.0) * w * 0.5 * -sign,
                            (rng.random_range(0.0..1.0) - 0.5) * w,
                        );
                        (start, goal)
                    }
                };
                let r = g.human_radius;
                let clear_of = |p: Vec2, q: Vec2, rq: f64| (p - q).norm() >= r + rq + gap;
                let ok = clear_of(start, rs, robot.radius)
                    && clear_of(goal, rg, robot.radius)
                    && out.iter().all(|h| clear_of(start, h.start, h.radius) && clear_of(goal, h.goal, h.radius))
                    && self.obstacles.distance(start) > r
                    && self.obstacles.distance(goal) > r;
                if ok {
                    placed = Some((start, goal));
                    break;
                }
            }
            let Some((start, goal)) = placed else {
                return Err(ScenarioError::Crowded { source_name: self.source.clone(), index, attempts: ATTEMPTS });
            };
            out.push(HumanPlacement {
                start,
                goal,
                radius: g.human_radius,
                v_pref: g.human_v_pref,
                behavior: Behavior::Goal,
                waypoints: Vec::new(),
                group: None,
            });
        }
        Ok(out)
    }
}

/// A scenario file for tests with the keys every scenario needs, `robot` holding more `[robot]`
/// keys and `tables` more tables (before `[map]`), so that a test spells out only what it is about.
#[cfg(test)]
pub(crate) fn scenario_text(
    name: &str,
    time_limit: f64,
    [start, goal]: [[f64; 2]; 2],
    robot: &str,
    tables: &str,
    bounds: [[f64; 2]; 2],
) -> String {
    format!(
        "name = \"{name}\"\ntime_limit = {time_limit:?}\n[robot]\nstart = {start:?}\ngoal = {goal:?}\n{robot}{tables}\
         [map]\nbounds = {bounds:?}\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_scenario_is_said_once_in_an_error_chain() {
        let e = Scenario::load("no/such/scenario.toml").unwrap_err();
        // As anyhow's `{:#}` (what the CLI prints) walks it.
        let mut chain = e.to_string();
        let mut next = std::error::Error::source(&e);
        while let Some(cause) = next {
            chain += &format!(": {cause}");
            next = cause.source();
        }
        assert_eq!(chain.matches("not a shipped scenario").count(), 1, "{chain}");
        assert!(chain.contains("no/such/scenario.toml"), "{chain}");
    }
    use rand::SeedableRng;

    #[test]
    fn every_shipped_scenario_parses_and_places_its_crowd() {
        for (name, _) in SHIPPED {
            let s = Scenario::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(s.spec.name, name);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let humans = s.place_humans(&mut rng).unwrap();
            assert!(!humans.is_empty(), "{name} has pedestrians");
        }
        let s4 = Scenario::load("paper_s4").unwrap();
        assert_eq!(s4.obstacles.polygons().len(), 1);
    }

    #[test]
    fn unknown_key_is_named_with_the_file() {
        let text = SHIPPED[0].1.replace("spawn_noise = 0.5", "spawn_nois = 0.5");
        let err = Scenario::from_toml(&text, "my.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.starts_with("my.toml"), "{err}");
        assert!(err.contains("spawn_nois"), "{err}");
    }

    #[test]
    fn bad_values_name_their_key() {
        let text = SHIPPED[3].1.replace("radius = 0.3", "radius = -0.3");
        let err = Scenario::from_toml(&text, "s1.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.contains("s1.toml") && err.contains("robot.radius"), "{err}");
        let text = SHIPPED[5].1.replace("behavior = \"loop\"", "behavior = \"goal\"");
        let err = Scenario::from_toml(&text, "s3.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.contains("crowd.humans[0].waypoints"), "{err}");
        let text = SHIPPED[6].1.replace("kind = \"segment\"", "kind = \"circle\"");
        let err = Scenario::from_toml(&text, "s4.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.contains("s4.toml") && err.contains("circle"), "{err}");
        let err = Scenario::load("no/such/file.toml").unwrap_err().to_string();
        assert!(err.contains("no/such/file.toml"), "{err}");
    }

    #[test]
    fn optional_keys_default_and_empty_worlds_are_allowed() {
        let text = scenario_text("empty", 10.0, [[0.0, 0.0], [1.0, 0.0]], "", "", [[-2.0, -2.0], [2.0, 2.0]]);
        let s = Scenario::from_toml(&text, "empty.toml", ScenarioLimits::default()).unwrap();
        assert_eq!(s.spec.time_step, 0.25);
        assert_eq!(s.spec.robot.radius, 0.3);
        assert_eq!(s.spec.robot.kinematics, Kinematics::Unicycle);
        assert_eq!(s.spec.map.resolution, 0.1);
        assert!(s.obstacles.is_empty());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        assert!(s.place_humans(&mut rng).unwrap().is_empty());
    }

    #[test]
    fn limits_refuse_oversized_scenarios() {
        let text = SHIPPED[0].1.replace("count = 5", "count = 500");
        let err = Scenario::from_toml(&text, "big.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.contains("500 pedestrians"), "{err}");
        let text = SHIPPED[0].1.replace("resolution = 0.1", "resolution = 0.001");
        let err = Scenario::from_toml(&text, "fine.toml", ScenarioLimits::default()).unwrap_err().to_string();
        assert!(err.contains("grid cells"), "{err}");
    }
}
