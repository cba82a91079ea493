//! Scenario families: seeded generators of the situations a crowd-navigation policy is judged
//! on (`socialstar suite`). A family turns a seed into a whole layout — walls, robot, people —
//! so that 100 seeds are 100 different corridors, doors or crowds, not one file replayed.
//!
//! Seeds live in three disjoint ranges ([`Split`]): the suite's test seeds, validation and
//! training. A layout depends only on (family, split, index), so the training mix can draw from
//! the same generators without ever meeting a test layout.
//!
//! Every family has two spreads ([`Spread`]): `Test` is what the suite measures (the ranges of
//! issue 7), `Wide` widens every range (narrower and wider passages, more and faster people,
//! ORCA crowds, holonomic robots, other speeds) so that training on it does not teach the exact
//! test distribution. Layouts are mirrored and turned by a multiple of 90°, which keeps walls on
//! the grid's axes.

use crate::crowd::{Behavior, CrowdModelKind};
use crate::scenario::{
    CrowdSpec, GeneratorKind, GeneratorSpec, HumanSpec, Kinematics, MapSpec, ObstacleSpec, RobotSpec, Scenario,
    ScenarioError, ScenarioLimits, ScenarioSpec, SHIPPED,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Which of the three disjoint seed ranges a layout comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// The suite's test layouts: indices 0, 1, 2, …
    Test,
    /// Checkpoint selection.
    Validation,
    /// The training mix.
    Train,
}

impl Split {
    /// Indices per split: a split's seeds are `base + index` with index below this.
    pub const SPAN: u64 = 1 << 40;

    /// The generator seed of layout `index` of this split.
    pub fn seed(self, index: u64) -> u64 {
        let base = match self {
            Split::Test => 0,
            Split::Validation => Self::SPAN,
            Split::Train => 2 * Self::SPAN,
        };
        base + index % Self::SPAN
    }
}

/// How wide the family's ranges are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spread {
    /// The suite's ranges.
    Test,
    /// Wider ranges and more variety, for training.
    Wide,
}

/// A scenario family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// CrowdNav's circle crossing with 5, 10 or 20 people.
    Circle(usize),
    /// CrowdNav's square crossing, 5–10 people.
    SquareCrossing,
    /// A corridor 2.5–4 m wide with 2–6 people walking against the robot, which they do not see.
    Corridor,
    /// A corridor with 1–3 slower people walking the robot's way.
    Overtaking,
    /// A wall with a 1.2–1.8 m door that 2–6 people cross both ways.
    Door,
    /// An L-shaped corridor: people come round the corner toward the robot.
    Corner,
    /// Groups of 2–4 people standing near the path and near the goal, a few walkers.
    Groups,
    /// A shipped paper scenario (1–4) with its pedestrians' starts jittered.
    Paper(u8),
}

/// Every family the suite runs, in its order.
pub const ALL: [Family; 13] = [
    Family::Circle(5),
    Family::Circle(10),
    Family::Circle(20),
    Family::SquareCrossing,
    Family::Corridor,
    Family::Overtaking,
    Family::Door,
    Family::Corner,
    Family::Groups,
    Family::Paper(1),
    Family::Paper(2),
    Family::Paper(3),
    Family::Paper(4),
];

/// Largest jitter of a paper scenario's pedestrian starts (m, each axis).
pub const PAPER_JITTER: f64 = 0.5;

impl Family {
    /// The family's name (`circle_5`, `corridor`, `paper_s3`, …).
    pub fn name(self) -> String {
        match self {
            Family::Circle(n) => format!("circle_{n}"),
            Family::SquareCrossing => "square_crossing".into(),
            Family::Corridor => "corridor".into(),
            Family::Overtaking => "overtaking".into(),
            Family::Door => "door".into(),
            Family::Corner => "corner".into(),
            Family::Groups => "groups".into(),
            Family::Paper(k) => format!("paper_s{k}"),
        }
    }

    /// The family called `name`, if any.
    pub fn by_name(name: &str) -> Option<Self> {
        ALL.iter().copied().find(|f| f.name() == name)
    }

    /// One line on what the family holds, for the suite's tables.
    pub fn description(self) -> String {
        match self {
            Family::Circle(n) => format!("{n} people on a 4 m circle walking to the antipodes (CrowdNav)"),
            Family::SquareCrossing => "5–10 people crossing a square (CrowdNav)".into(),
            Family::Corridor => "corridor 2.5–4 m wide, 2–6 people walking against the robot".into(),
            Family::Overtaking => "corridor 2.5–4 m wide, 1–3 people at 0.3–0.5 m/s walking the robot's way".into(),
            Family::Door => {
                "a wall with a 1.2–1.8 m door, 2–6 people crossing it both ways (opposite ways ≥ 2 s apart)".into()
            }
            Family::Corner => "an L-turn 2–3.5 m wide, 1–4 people coming round the corner".into(),
            Family::Groups => "2–3 standing groups near the path and the goal, 0–2 walkers".into(),
            Family::Paper(k) => format!("paper_s{k} with each pedestrian's start jittered by up to ±{PAPER_JITTER} m"),
        }
    }

    /// The scenario of layout `index` of `split`, with the given spread. Deterministic; a layout
    /// a generator cannot realise (a person drawn on a wall) is redrawn from the same stream.
    pub fn scenario(self, split: Split, index: u64, spread: Spread) -> Result<Scenario, ScenarioError> {
        let seed = split.seed(index);
        let source = format!("{}#{seed}", self.name());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(self.stream());
        let mut last = None;
        for _ in 0..100 {
            let spec = self.draw(&mut rng, spread);
            match Scenario::from_spec(spec, &source, ScenarioLimits::default()) {
                Ok(s) if clear_of_obstacles(&s) => return Ok(s),
                Ok(_) => {}
                Err(e) => last = Some(e),
            }
        }
        // Draws are valid far more often than not (the tests check hundreds), so this is a
        // generator bug, reported rather than looped on.
        Err(last.unwrap_or_else(|| ScenarioError::Invalid {
            source_name: source,
            key: "family".into(),
            problem: "could not place its people clear of the walls in 100 draws".into(),
        }))
    }

    fn stream(self) -> u64 {
        match self {
            Family::Circle(n) => 100 + n as u64,
            Family::SquareCrossing => 1,
            Family::Corridor => 2,
            Family::Overtaking => 3,
            Family::Door => 4,
            Family::Corner => 5,
            Family::Groups => 6,
            Family::Paper(k) => 10 + k as u64,
        }
    }

    fn draw(self, rng: &mut ChaCha8Rng, spread: Spread) -> ScenarioSpec {
        let wide = spread == Spread::Wide;
        let mut spec = match self {
            Family::Circle(n) => crossing(rng, wide, GeneratorKind::CircleCrossing, n),
            Family::SquareCrossing => {
                let n = if wide { rng.random_range(3..=12) } else { rng.random_range(5..=10) };
                crossing(rng, wide, GeneratorKind::SquareCrossing, n)
            }
            Family::Corridor => corridor(rng, wide, Flow::Counter),
            Family::Overtaking => corridor(rng, wide, Flow::Along),
            Family::Door => door(rng, wide),
            Family::Corner => corner(rng, wide),
            Family::Groups => groups(rng, wide),
            Family::Paper(k) => paper(rng, k, wide),
        };
        spec.name = self.name();
        if !matches!(self, Family::Paper(_) | Family::Circle(_) | Family::SquareCrossing) {
            orient(&mut spec, rng);
        }
        if wide {
            vary_robot_and_crowd(&mut spec, rng);
        }
        spec
    }
}

/// Whether the robot's start and goal and every pedestrian's start and goal are clear of walls.
fn clear_of_obstacles(s: &Scenario) -> bool {
    let clear = |p: [f64; 2], r: f64| s.obstacles.distance(crate::Vec2::new(p[0], p[1])) > r + 0.15;
    let robot = &s.spec.robot;
    clear(robot.start, robot.radius)
        && clear(robot.goal, robot.radius)
        && s.spec.crowd.humans.iter().all(|h| {
            clear(h.start, h.radius)
                && h.goal.is_none_or(|g| clear(g, h.radius))
                && h.waypoints.iter().flatten().all(|w| clear(*w, h.radius))
        })
}

fn robot(start: [f64; 2], goal: [f64; 2], v_pref: f64) -> RobotSpec {
    RobotSpec { start, goal, heading: None, radius: 0.3, v_pref, kinematics: Kinematics::Unicycle }
}

fn walker(start: [f64; 2], goal: [f64; 2], v_pref: f64) -> HumanSpec {
    HumanSpec { start, goal: Some(goal), radius: 0.3, v_pref, behavior: Behavior::Goal, waypoints: None, group: None }
}

fn stander(at: [f64; 2]) -> HumanSpec {
    HumanSpec { behavior: Behavior::Static, goal: None, ..walker(at, at, 0.0) }
}

fn sfm_crowd(humans: Vec<HumanSpec>) -> CrowdSpec {
    CrowdSpec { model: CrowdModelKind::Sfm, robot_visible: false, observation_noise: 0.05, humans, generator: None }
}

fn wall(from: [f64; 2], to: [f64; 2]) -> ObstacleSpec {
    ObstacleSpec::Segment { from, to, thickness: 0.2 }
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> ObstacleSpec {
    ObstacleSpec::Polygon { points: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]] }
}

/// A generated layout: the robot walks a route of about `length` m among `humans` (a
/// social-force crowd) and `obstacles` on a map of `bounds`; `Family::draw` names it.
fn layout(
    robot: RobotSpec,
    length: f64,
    humans: Vec<HumanSpec>,
    obstacles: Vec<ObstacleSpec>,
    bounds: [[f64; 2]; 2],
) -> ScenarioSpec {
    ScenarioSpec {
        name: String::new(),
        time_step: 0.25,
        time_limit: time_limit(length, robot.v_pref),
        robot,
        crowd: sfm_crowd(humans),
        obstacles,
        map: MapSpec { resolution: 0.1, bounds },
    }
}

/// The time limit for a route of `length` m at `v_pref`: twice the free-walking time plus 10 s,
/// at least 25 s.
fn time_limit(length: f64, v_pref: f64) -> f64 {
    (2.0 * length / v_pref + 10.0).max(25.0).round()
}

fn far_apart(p: [f64; 2], others: &[HumanSpec], gap: f64) -> bool {
    others.iter().all(|h| (h.start[0] - p[0]).hypot(h.start[1] - p[1]) >= gap)
}

/// CrowdNav's generators: the robot across a 4 m circle, the people placed per episode.
fn crossing(rng: &mut ChaCha8Rng, wide: bool, kind: GeneratorKind, count: usize) -> ScenarioSpec {
    let angle = rng.random_range(0.0..TAU);
    let r = 4.0;
    let start = [r * angle.cos(), r * angle.sin()];
    let goal = [-start[0], -start[1]];
    let v_pref = if wide { rng.random_range(0.6..=1.2) } else { 1.0 };
    let count = if wide && kind == GeneratorKind::CircleCrossing { rng.random_range(3..=20) } else { count };
    let radius: f64 = match kind {
        GeneratorKind::CircleCrossing if wide => rng.random_range(3.5..5.0),
        GeneratorKind::CircleCrossing => 4.0,
        GeneratorKind::SquareCrossing => 10.0,
    };
    let half = if kind == GeneratorKind::SquareCrossing { 7.0 } else { radius.max(4.0) + 3.0 };
    ScenarioSpec {
        name: String::new(),
        time_step: 0.25,
        // Denser crowds take longer to cross (or to wait out).
        time_limit: match count {
            0..=5 => 25.0,
            6..=10 => 30.0,
            _ => 40.0,
        },
        robot: RobotSpec { heading: None, ..robot(start, goal, v_pref) },
        crowd: CrowdSpec {
            generator: Some(GeneratorSpec {
                kind,
                count,
                radius,
                spawn_noise: 0.5,
                human_radius: 0.3,
                human_v_pref: if wide { rng.random_range(0.5..1.3) } else { 1.0 },
            }),
            ..sfm_crowd(Vec::new())
        },
        obstacles: Vec::new(),
        map: MapSpec { resolution: 0.1, bounds: [[-half, -half], [half, half]] },
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Flow {
    /// People walk toward the robot.
    Counter,
    /// Slower people walk ahead of the robot, its way.
    Along,
}

/// A straight corridor along x; the robot walks from x = −6 to x = +6.
fn corridor(rng: &mut ChaCha8Rng, wide: bool, flow: Flow) -> ScenarioSpec {
    let w = if wide { rng.random_range(1.8..5.0) } else { rng.random_range(2.5..4.0) };
    let half_len = 8.0;
    let y_free = w / 2.0 - 0.45;
    let v_pref = if wide { rng.random_range(0.5..1.2) } else { rng.random_range(0.7..1.0) };
    let start = [-6.0, rng.random_range(-y_free..y_free) * 0.5];
    let goal = [6.0, rng.random_range(-y_free..y_free) * 0.5];
    let mut humans: Vec<HumanSpec> = Vec::new();
    let count = match (flow, wide) {
        (Flow::Counter, false) => rng.random_range(2..=6),
        (Flow::Counter, true) => rng.random_range(1..=8),
        (Flow::Along, false) => rng.random_range(1..=3),
        (Flow::Along, true) => rng.random_range(1..=4),
    };
    for _ in 0..200 {
        if humans.len() == count {
            break;
        }
        let y = rng.random_range(-y_free..=y_free);
        let (x, gx, v) = match flow {
            Flow::Counter => (
                rng.random_range(-1.0..7.0),
                -half_len + 0.4,
                if wide { rng.random_range(0.5..1.5) } else { rng.random_range(0.8..1.3) },
            ),
            Flow::Along => (
                rng.random_range(-4.0..2.0),
                half_len - 0.4,
                if wide { rng.random_range(0.2..0.6) } else { rng.random_range(0.3..0.5) },
            ),
        };
        let p = [x, y];
        // People keep to a lane: their goal is across the corridor's length, within ±0.3 m of
        // where they started (the wide spread also has some walk diagonally).
        let gy = if wide && rng.random_bool(0.3) {
            rng.random_range(-y_free..=y_free)
        } else {
            (y + rng.random_range(-0.3..=0.3f64)).clamp(-y_free, y_free)
        };
        // Walkers abreast are at least 0.9 m apart; one behind another at least 1.5 m.
        let clear = humans.iter().all(|h| (h.start[0] - x).abs() >= 1.5 || (h.start[1] - y).abs() >= 0.9);
        if clear && (x - start[0]).hypot(y - start[1]) > 1.5 {
            humans.push(walker(p, [gx, gy], v));
        }
        // In the wide spread a counter-flow may carry one walker the robot's way too.
        if wide && flow == Flow::Counter && humans.len() < count && rng.random_bool(0.1) {
            let p = [rng.random_range(-4.0..0.0), rng.random_range(-y_free..=y_free)];
            if far_apart(p, &humans, 0.9) && (p[0] - start[0]).hypot(p[1] - start[1]) > 1.5 {
                humans.push(walker(p, [half_len - 0.4, p[1]], rng.random_range(0.3..0.8)));
            }
        }
    }
    let wall_y = w / 2.0 + 0.1;
    let walls = vec![wall([-half_len, wall_y], [half_len, wall_y]), wall([-half_len, -wall_y], [half_len, -wall_y])];
    layout(robot(start, goal, v_pref), 12.0, humans, walls, [[-half_len, -wall_y - 0.3], [half_len, wall_y + 0.3]])
}

/// A wall across a room at x = 0 with one door; the robot crosses from x < 0 to x > 0.
fn door(rng: &mut ChaCha8Rng, wide: bool) -> ScenarioSpec {
    let width = if wide { rng.random_range(1.0..2.4) } else { rng.random_range(1.2..1.8) };
    let centre = rng.random_range(-1.5..1.5);
    let half = 6.0;
    let v_pref = if wide { rng.random_range(0.5..1.2) } else { rng.random_range(0.7..1.0) };
    let start = [-rng.random_range(3.5..5.0), rng.random_range(-2.0..2.0)];
    let goal = [rng.random_range(3.5..5.0), rng.random_range(-2.0..2.0)];
    let count = if wide { rng.random_range(1..=8) } else { rng.random_range(2..=6) };
    let mut humans: Vec<HumanSpec> = Vec::new();
    for _ in 0..200 {
        if humans.len() == count {
            break;
        }
        // Both ways: a person starts on either side, 1–5 m from the wall, and ends on the other.
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let p = [side * rng.random_range(1.0..5.0), rng.random_range(-4.5..4.5)];
        let g = [-side * rng.random_range(2.0..5.0), rng.random_range(-4.5..4.5)];
        let v = if wide { rng.random_range(0.5..1.4) } else { rng.random_range(0.6..1.2) };
        // People going opposite ways reach the door at least 2 s apart (1.5 s in the wide
        // spread): social-force walkers meeting head-on in a doorway stand each other off
        // until one gives way (`Human::patience_s`), and a door blocked most of the episode
        // would test the crowd model more than the robot.
        let arrival = |h: &HumanSpec| h.start[0].abs() / h.v_pref;
        let gap = if wide { 1.5 } else { 2.0 };
        let staggered =
            humans.iter().all(|h| h.start[0].signum() == side || (arrival(h) - p[0].abs() / v).abs() >= gap);
        if staggered && far_apart(p, &humans, 0.9) && (p[0] - start[0]).hypot(p[1] - start[1]) > 1.5 {
            humans.push(walker(p, g, v));
        }
    }
    let walls = vec![wall([0.0, -half], [0.0, centre - width / 2.0]), wall([0.0, centre + width / 2.0], [0.0, half])];
    layout(robot(start, goal, v_pref), 10.0, humans, walls, [[-half, -half], [half, half]])
}

/// An L-shaped corridor of width w: a leg along x (y in ±w/2, x up to w/2) and a leg along y
/// (x in ±w/2, y from −w/2 up). The robot walks the x leg and turns up the y leg; people come
/// down the y leg and turn into the x leg, round the corner the robot cannot see past.
fn corner(rng: &mut ChaCha8Rng, wide: bool) -> ScenarioSpec {
    let w = if wide { rng.random_range(1.8..4.0) } else { rng.random_range(2.0..3.5) };
    let h = w / 2.0;
    let (lo, hi) = (-8.0, 8.0);
    let v_pref = if wide { rng.random_range(0.5..1.2) } else { rng.random_range(0.7..1.0) };
    let free = h - 0.45;
    let start = [-6.0, rng.random_range(-free..free) * 0.5];
    let goal = [rng.random_range(-free..free) * 0.5, 6.0];
    let count = if wide { rng.random_range(1..=6) } else { rng.random_range(1..=4) };
    let mut humans: Vec<HumanSpec> = Vec::new();
    for _ in 0..200 {
        if humans.len() == count {
            break;
        }
        // Most walk down and round the corner toward the robot; some go the robot's way.
        let p = if rng.random_bool(0.8) {
            [rng.random_range(-free..=free), rng.random_range(2.0..7.5)]
        } else {
            [rng.random_range(-3.0..0.0), rng.random_range(-free..=free)]
        };
        let toward_robot = p[1] > h;
        let g = if toward_robot {
            [lo + 0.4, rng.random_range(-free..=free)]
        } else {
            [rng.random_range(-free..=free), hi - 0.4]
        };
        let v = if wide { rng.random_range(0.5..1.4) } else { rng.random_range(0.7..1.2) };
        if far_apart(p, &humans, 0.9) && (p[0] - start[0]).hypot(p[1] - start[1]) > 1.5 {
            humans.push(walker(p, g, v));
        }
    }
    // Below the x leg, right of the y leg, and the inside of the turn.
    let walls = vec![rect(lo, lo, hi, -h), rect(h, -h, hi, hi), rect(lo, h, -h, hi)];
    layout(robot(start, goal, v_pref), 12.0, humans, walls, [[lo, lo], [hi, hi]])
}

/// An open room: the robot walks ~10 m past standing groups (one near the straight path, one
/// near the goal, perhaps a third) and 0–2 walkers.
fn groups(rng: &mut ChaCha8Rng, wide: bool) -> ScenarioSpec {
    let v_pref = if wide { rng.random_range(0.5..1.2) } else { rng.random_range(0.7..1.0) };
    let start = [-5.0, rng.random_range(-1.5..1.5)];
    let goal = [5.0, rng.random_range(-1.5..1.5)];
    let (dx, dy): (f64, f64) = (goal[0] - start[0], goal[1] - start[1]);
    let len = dx.hypot(dy);
    let (ux, uy) = (dx / len, dy / len);
    let mut humans: Vec<HumanSpec> = Vec::new();
    let mut group = 0u32;
    let mut place_group = |centre: [f64; 2], rng: &mut ChaCha8Rng, humans: &mut Vec<HumanSpec>| {
        let n = rng.random_range(2..=4);
        let ring = rng.random_range(0.45..0.75);
        let phase = rng.random_range(0.0..TAU);
        for k in 0..n {
            let a = phase + TAU * k as f64 / n as f64;
            humans.push(HumanSpec {
                group: Some(group),
                ..stander([centre[0] + ring * a.cos(), centre[1] + ring * a.sin()])
            });
        }
        group += 1;
    };
    // Near the path: its centre 1.0–1.8 m off the straight line, 30–70 % of the way.
    let along = rng.random_range(0.3..0.7) * len;
    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let off = side * rng.random_range(1.0..1.8);
    place_group([start[0] + ux * along - uy * off, start[1] + uy * along + ux * off], rng, &mut humans);
    // Near the goal: 1.6–2.4 m from it, anywhere around.
    let a = rng.random_range(0.0..TAU);
    let d = rng.random_range(1.6..2.4);
    place_group([goal[0] + d * a.cos(), goal[1] + d * a.sin()], rng, &mut humans);
    if rng.random_bool(0.5) || wide {
        let along = rng.random_range(0.2..0.8) * len;
        let off = -side * rng.random_range(1.2..2.5);
        place_group([start[0] + ux * along - uy * off, start[1] + uy * along + ux * off], rng, &mut humans);
    }
    let walkers = if wide { rng.random_range(0..=4) } else { rng.random_range(0..=2) };
    for _ in 0..walkers * 20 {
        if humans.iter().filter(|h| h.behavior == Behavior::Goal).count() == walkers {
            break;
        }
        let p = [rng.random_range(-4.0..4.0), if rng.random_bool(0.5) { -5.5 } else { 5.5 }];
        let g = [rng.random_range(-4.0..4.0), -p[1]];
        if far_apart(p, &humans, 1.0) {
            humans.push(walker(p, g, rng.random_range(0.6..1.2)));
        }
    }
    // Standing people must leave the start and goal free.
    humans.retain(|h| {
        let clear = |q: [f64; 2]| (h.start[0] - q[0]).hypot(h.start[1] - q[1]) > 1.0;
        clear(start) && clear(goal)
    });
    layout(robot(start, goal, v_pref), len, humans, Vec::new(), [[-7.0, -7.0], [7.0, 7.0]])
}

/// A shipped paper scenario with every pedestrian's start (and route, which moves with it)
/// shifted by up to ±[`PAPER_JITTER`] m.
fn paper(rng: &mut ChaCha8Rng, k: u8, wide: bool) -> ScenarioSpec {
    let name = format!("paper_s{k}");
    let text = SHIPPED.iter().find(|(n, _)| *n == name).map(|(_, t)| *t).unwrap_or(SHIPPED[3].1);
    let mut spec: ScenarioSpec = toml::from_str(text).unwrap_or_else(|e| panic!("shipped {name}: {e}"));
    let j = if wide { 2.0 * PAPER_JITTER } else { PAPER_JITTER };
    for h in &mut spec.crowd.humans {
        let d = [rng.random_range(-j..=j), rng.random_range(-j..=j)];
        let shift = |p: &mut [f64; 2]| {
            p[0] += d[0];
            p[1] += d[1];
        };
        shift(&mut h.start);
        match h.behavior {
            // A loop walker's circle moves with it; a goal walker keeps its goal.
            Behavior::Loop => {
                if let Some(g) = h.goal.as_mut() {
                    shift(g);
                }
                h.waypoints.iter_mut().flatten().for_each(shift);
            }
            Behavior::Static => h.goal = Some(h.start),
            Behavior::Goal => {}
        }
    }
    spec
}

/// Mirrors the layout across x with probability ½, then turns it by 0, 90, 180 or 270°: the
/// same situation in four headings, walls still on the grid's axes.
fn orient(spec: &mut ScenarioSpec, rng: &mut ChaCha8Rng) {
    let mirror = rng.random_bool(0.5);
    let quarter = rng.random_range(0..4);
    let map = |p: &mut [f64; 2]| {
        let (mut x, mut y) = (p[0], p[1]);
        if mirror {
            y = -y;
        }
        for _ in 0..quarter {
            (x, y) = (-y, x);
        }
        *p = [x, y];
    };
    map(&mut spec.robot.start);
    map(&mut spec.robot.goal);
    for h in &mut spec.crowd.humans {
        map(&mut h.start);
        if let Some(g) = h.goal.as_mut() {
            map(g);
        }
        h.waypoints.iter_mut().flatten().for_each(map);
    }
    for o in &mut spec.obstacles {
        match o {
            ObstacleSpec::Segment { from, to, .. } => {
                map(from);
                map(to);
            }
            ObstacleSpec::Polygon { points } => points.iter_mut().for_each(map),
        }
    }
    let [mut a, mut b] = spec.map.bounds;
    map(&mut a);
    map(&mut b);
    spec.map.bounds = [[a[0].min(b[0]), a[1].min(b[1])], [a[0].max(b[0]), a[1].max(b[1])]];
}

/// The wide spread's extra variety: the robot's kinematics, heading and noise, ORCA crowds and
/// people who see the robot.
fn vary_robot_and_crowd(spec: &mut ScenarioSpec, rng: &mut ChaCha8Rng) {
    if rng.random_bool(0.2) {
        spec.robot.kinematics = Kinematics::Holonomic;
    }
    if rng.random_bool(0.3) {
        spec.robot.heading = Some(rng.random_range(-PI..PI));
    }
    spec.crowd.observation_noise = rng.random_range(0.0..0.1);
    if rng.random_bool(0.25) {
        spec.crowd.model = CrowdModelKind::Orca;
    }
    if rng.random_bool(0.15) {
        spec.crowd.robot_visible = true;
    }
    for h in &mut spec.crowd.humans {
        h.radius = rng.random_range(0.25..0.35);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, EnvConfig};

    #[test]
    fn splits_are_disjoint() {
        let max = Split::SPAN - 1;
        assert!(Split::Test.seed(max) < Split::Validation.seed(0));
        assert!(Split::Validation.seed(max) < Split::Train.seed(0));
        assert_eq!(Split::Test.seed(7), 7);
    }

    #[test]
    fn every_family_draws_layouts_that_run() {
        for family in ALL {
            assert_eq!(Family::by_name(&family.name()), Some(family));
            for spread in [Spread::Test, Spread::Wide] {
                for i in 0..20 {
                    let s = family.scenario(Split::Test, i, spread).unwrap();
                    let mut env = Env::new(s.clone(), EnvConfig::default())
                        .unwrap_or_else(|e| panic!("{} #{i}: {e}", family.name()));
                    let obs = env.reset(i).unwrap_or_else(|e| panic!("{} #{i}: {e}", family.name()));
                    assert!(obs.d_g.is_finite() && obs.d_g > 2.0, "{} #{i}: d_g {}", family.name(), obs.d_g);
                }
            }
        }
    }

    #[test]
    fn layouts_are_deterministic_and_differ_by_seed_and_split() {
        for family in [Family::Corridor, Family::Door, Family::Groups, Family::Paper(3)] {
            let a = family.scenario(Split::Test, 3, Spread::Test).unwrap().spec;
            assert_eq!(a, family.scenario(Split::Test, 3, Spread::Test).unwrap().spec);
            assert_ne!(a, family.scenario(Split::Test, 4, Spread::Test).unwrap().spec);
            assert_ne!(a, family.scenario(Split::Train, 3, Spread::Test).unwrap().spec);
        }
    }

    #[test]
    fn the_test_ranges_hold() {
        for i in 0..100 {
            let s = Family::Corridor.scenario(Split::Test, i, Spread::Test).unwrap().spec;
            let n = s.crowd.humans.len();
            assert!((2..=6).contains(&n), "corridor #{i}: {n} people");
            assert!(!s.crowd.robot_visible);
            let s = Family::Door.scenario(Split::Test, i, Spread::Test).unwrap().spec;
            assert_eq!(s.obstacles.len(), 2);
            let s = Family::Overtaking.scenario(Split::Test, i, Spread::Test).unwrap().spec;
            assert!(s.crowd.humans.iter().all(|h| (0.3..0.5).contains(&h.v_pref)));
        }
    }
}
