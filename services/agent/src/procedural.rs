//! The procedural training mix: random rooms with walls, doors, corridors and L-blocks, 0–10
//! pedestrians (Social Force or ORCA, crossing, walking between random points or standing),
//! random robot speed, start, goal and heading. Training on this mix, never on the shipped
//! files alone, is what lets the model meet scenarios it has not seen.

use rand::Rng;
use serde::{Deserialize, Serialize};
use socialstar_sim::crowd::{Behavior, CrowdModelKind};
use socialstar_sim::families::{Family, Split, Spread};
use socialstar_sim::scenario::{
    CrowdSpec, GeneratorKind, GeneratorSpec, HumanSpec, Kinematics, MapSpec, ObstacleSpec, RobotSpec, Scenario,
    ScenarioLimits, ScenarioSpec,
};
use std::f64::consts::{PI, TAU};

/// Shape of the mix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProceduralConfig {
    /// Most pedestrians in one scenario.
    pub max_humans: usize,
    /// Robot preferred speed range (m/s).
    pub v_pref: [f64; 2],
    /// Share of holonomic robots (the rest are unicycles).
    pub holonomic_share: f64,
    /// Share of ORCA crowds (the rest are Social Force).
    pub orca_share: f64,
    /// Share of scenarios with static obstacles.
    pub obstacle_share: f64,
    /// Share of the CrowdNav circle crossing layout (robot across a 4 m circle of people).
    pub circle_share: f64,
    /// Share of short runs: the goal 1–3.5 m away, any heading, people often standing near it.
    /// A crossing leaves the robot in such states (turned away to let someone pass, its goal a
    /// metre off, people standing at their own goals), and without them in the mix the network's
    /// value there is flat in the heading, so the robot dithers in place until it times out.
    pub short_share: f64,
    /// Largest observation noise std (m, m/s); each scenario draws from [0, this].
    pub max_noise: f64,
    /// Share of situations drawn from the scenario families' wide spread (corridors with
    /// counter-flow and overtaking, doors crossed both ways, L-turns, standing groups), from
    /// their training split: layouts the suite never tests, with ranges wider than its own.
    pub family_share: f64,
}

/// The families the training mix draws from. The circle and square crossings are already in
/// the mix through CrowdNav's generators; the paper's scenarios are never trained on.
pub const TRAINING_FAMILIES: [Family; 5] =
    [Family::Corridor, Family::Overtaking, Family::Door, Family::Corner, Family::Groups];

impl Default for ProceduralConfig {
    fn default() -> Self {
        Self {
            max_humans: 10,
            v_pref: [0.5, 1.0],
            holonomic_share: 0.2,
            orca_share: 0.3,
            obstacle_share: 0.5,
            circle_share: 0.35,
            short_share: 0.3,
            max_noise: 0.1,
            family_share: 0.0,
        }
    }
}

impl ProceduralConfig {
    /// Checks ranges; messages name the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.max_humans > 200 {
            return Err(format!("`procedural.max_humans` must be ≤ 200, got {}", self.max_humans));
        }
        let [lo, hi] = self.v_pref;
        if !(lo > 0.0 && hi >= lo && hi <= 5.0) {
            return Err(format!("`procedural.v_pref` must be 0 < min ≤ max ≤ 5, got {:?}", self.v_pref));
        }
        for (k, v) in [
            ("holonomic_share", self.holonomic_share),
            ("orca_share", self.orca_share),
            ("obstacle_share", self.obstacle_share),
            ("circle_share", self.circle_share),
            ("short_share", self.short_share),
            ("family_share", self.family_share),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("`procedural.{k}` must be in [0, 1], got {v}"));
            }
        }
        if !(self.max_noise >= 0.0 && self.max_noise <= 1.0) {
            return Err(format!("`procedural.max_noise` must be in [0, 1], got {}", self.max_noise));
        }
        Ok(())
    }
}

const HALF: f64 = 7.0;

fn point(rng: &mut impl Rng, margin: f64) -> [f64; 2] {
    [rng.random_range(-HALF + margin..HALF - margin), rng.random_range(-HALF + margin..HALF - margin)]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn rotate(p: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// Random static obstacles roughly between the robot's start and goal, so they matter.
fn obstacles(rng: &mut impl Rng, start: [f64; 2], goal: [f64; 2]) -> Vec<ObstacleSpec> {
    let mid = [(start[0] + goal[0]) / 2.0, (start[1] + goal[1]) / 2.0];
    let along = (goal[1] - start[1]).atan2(goal[0] - start[0]);
    let across = along + PI / 2.0;
    let shift = rng.random_range(-1.5..1.5);
    let centre = [mid[0] + shift * along.cos(), mid[1] + shift * along.sin()];
    let at = |p: [f64; 2], angle: f64| {
        let q = rotate(p, angle);
        [centre[0] + q[0], centre[1] + q[1]]
    };
    let thickness = rng.random_range(0.1..0.3);
    match rng.random_range(0..4) {
        // A wall across the way, off-centre so one way round is shorter.
        0 => {
            let len = rng.random_range(1.5..4.0);
            let off = rng.random_range(-1.0..1.0);
            vec![ObstacleSpec::Segment {
                from: at([off - len / 2.0, 0.0], across),
                to: at([off + len / 2.0, 0.0], across),
                thickness,
            }]
        }
        // A wall with a door.
        1 => {
            let door = rng.random_range(1.0..1.8);
            let off = rng.random_range(-1.5..1.5);
            let reach = 5.0;
            vec![
                ObstacleSpec::Segment {
                    from: at([-reach, 0.0], across),
                    to: at([off - door / 2.0, 0.0], across),
                    thickness,
                },
                ObstacleSpec::Segment {
                    from: at([off + door / 2.0, 0.0], across),
                    to: at([reach, 0.0], across),
                    thickness,
                },
            ]
        }
        // A corridor along the way.
        2 => {
            let width = rng.random_range(1.4..3.0);
            let len = rng.random_range(2.0..5.0);
            vec![
                ObstacleSpec::Segment {
                    from: at([-len / 2.0, width / 2.0], along),
                    to: at([len / 2.0, width / 2.0], along),
                    thickness,
                },
                ObstacleSpec::Segment {
                    from: at([-len / 2.0, -width / 2.0], along),
                    to: at([len / 2.0, -width / 2.0], along),
                    thickness,
                },
            ]
        }
        // An L-shaped block.
        _ => {
            let (a, b, t) = (rng.random_range(1.5..3.0), rng.random_range(1.0..2.5), rng.random_range(0.3..0.7));
            let angle = rng.random_range(0.0..TAU);
            let pts = [[0.0, 0.0], [a, 0.0], [a, t], [t, t], [t, b], [0.0, b]];
            vec![ObstacleSpec::Polygon {
                points: pts.iter().map(|&p| at([p[0] - a / 2.0, p[1] - b / 2.0], angle)).collect(),
            }]
        }
    }
}

/// One random training scenario, drawn from `rng`.
pub fn sample(cfg: &ProceduralConfig, rng: &mut impl Rng) -> Scenario {
    sample_from(cfg, rng, Split::Train)
}

/// One random validation scenario: the training mix, but family layouts come from their
/// validation split.
pub fn sample_for_validation(cfg: &ProceduralConfig, rng: &mut impl Rng) -> Scenario {
    sample_from(cfg, rng, Split::Validation)
}

fn sample_from(cfg: &ProceduralConfig, rng: &mut impl Rng, split: Split) -> Scenario {
    if cfg.family_share > 0.0 && rng.random_bool(cfg.family_share) {
        let family = TRAINING_FAMILIES[rng.random_range(0..TRAINING_FAMILIES.len())];
        // A layout that cannot be drawn (never seen in the tests) falls back to the rooms below.
        if let Ok(s) = family.scenario(split, rng.random_range(0..Split::SPAN), Spread::Wide) {
            return s;
        }
    }
    loop {
        if let Ok(s) = try_sample(cfg, rng) {
            return s;
        }
    }
}

fn try_sample(cfg: &ProceduralConfig, rng: &mut impl Rng) -> Result<Scenario, String> {
    let v_pref = rng.random_range(cfg.v_pref[0]..=cfg.v_pref[1]);
    let kinematics = if rng.random_bool(cfg.holonomic_share) { Kinematics::Holonomic } else { Kinematics::Unicycle };
    let circle = rng.random_bool(cfg.circle_share);
    let short = !circle && rng.random_bool(cfg.short_share);
    let (start, goal) = if circle {
        let a = rng.random_range(0.0..TAU);
        let r = 4.0;
        ([r * a.cos(), r * a.sin()], [-r * a.cos(), -r * a.sin()])
    } else if short {
        // Started within 2.5 m of the centre, so the goal stays 1 m inside the map.
        let start = point(rng, HALF - 2.5);
        let (a, d) = (rng.random_range(0.0..TAU), rng.random_range(1.0..3.5));
        (start, [start[0] + d * a.cos(), start[1] + d * a.sin()])
    } else {
        let start = point(rng, 1.0);
        let mut goal = point(rng, 1.0);
        while dist(start, goal) < 4.0 {
            goal = point(rng, 1.0);
        }
        (start, goal)
    };
    let facing = (goal[1] - start[1]).atan2(goal[0] - start[0]);
    let heading = if !short && rng.random_bool(0.5) { facing } else { rng.random_range(-PI..PI) };
    let obstacles = if rng.random_bool(cfg.obstacle_share) { obstacles(rng, start, goal) } else { Vec::new() };
    let count = rng.random_range(0..=cfg.max_humans);
    let model = if rng.random_bool(cfg.orca_share) { CrowdModelKind::Orca } else { CrowdModelKind::Sfm };
    let mut humans = Vec::new();
    let generator = if circle || (!short && rng.random_bool(0.3)) {
        let kind =
            if circle || rng.random_bool(0.6) { GeneratorKind::CircleCrossing } else { GeneratorKind::SquareCrossing };
        Some(GeneratorSpec {
            kind,
            count,
            radius: if kind == GeneratorKind::CircleCrossing { rng.random_range(3.5..5.0) } else { 10.0 },
            spawn_noise: 0.5,
            human_radius: 0.3,
            human_v_pref: rng.random_range(0.5..1.2),
        })
    } else {
        for _ in 0..count {
            // In a short run, some people stand just beyond the robot's goal (or walk there and
            // stay), so that reaching it means passing them.
            let near_goal = short && rng.random_bool(0.4);
            let s = if near_goal {
                let (a, d) = (rng.random_range(0.0..TAU), rng.random_range(0.9..2.0));
                [goal[0] + d * a.cos(), goal[1] + d * a.sin()]
            } else {
                point(rng, 0.5)
            };
            if near_goal && dist(s, start) < 1.0 {
                continue; // not on the robot
            }
            let behavior = if near_goal || rng.random_bool(0.15) { Behavior::Static } else { Behavior::Goal };
            humans.push(HumanSpec {
                start: s,
                goal: Some(point(rng, 0.5)),
                radius: rng.random_range(0.25..0.35),
                v_pref: rng.random_range(0.4..1.2),
                behavior,
                waypoints: None,
                group: None,
            });
        }
        None
    };
    let length = dist(start, goal);
    let spec = ScenarioSpec {
        name: "procedural".into(),
        time_step: 0.25,
        time_limit: (2.5 * length / v_pref).clamp(25.0, 60.0),
        robot: RobotSpec { start, goal, heading: Some(heading), radius: 0.3, v_pref, kinematics },
        crowd: CrowdSpec {
            model,
            robot_visible: false,
            observation_noise: rng.random_range(0.0..=cfg.max_noise),
            humans,
            generator,
        },
        obstacles,
        map: MapSpec { resolution: 0.1, bounds: [[-HALF - 1.0, -HALF - 1.0], [HALF + 1.0, HALF + 1.0]] },
    };
    let scenario = Scenario::from_spec(spec, "procedural", ScenarioLimits::default()).map_err(|e| e.to_string())?;
    // Keep the robot's start and goal off the obstacles, and people off the walls.
    let clear = |p: [f64; 2], r: f64| scenario.obstacles.distance(socialstar_sim::Vec2::new(p[0], p[1])) > r + 0.2;
    if !clear(start, 0.3) || !clear(goal, 0.3) {
        return Err("start or goal on an obstacle".into());
    }
    if scenario
        .spec
        .crowd
        .humans
        .iter()
        .any(|h| !clear(h.start, h.radius) || h.goal.is_some_and(|g| !clear(g, h.radius)))
    {
        return Err("pedestrian on an obstacle".into());
    }
    Ok(scenario)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_mix_covers_walls_crowds_and_both_robots() {
        let cfg = ProceduralConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut walls, mut holo, mut orca, mut empty, mut short) = (0, 0, 0, 0, 0);
        for _ in 0..300 {
            let s = sample(&cfg, &mut rng);
            walls += usize::from(!s.obstacles.is_empty());
            holo += usize::from(s.spec.robot.kinematics == Kinematics::Holonomic);
            orca += usize::from(s.spec.crowd.model == CrowdModelKind::Orca);
            let n = s.spec.crowd.humans.len() + s.spec.crowd.generator.as_ref().map_or(0, |g| g.count);
            empty += usize::from(n == 0);
            let [sx, sy] = s.spec.robot.start;
            let [gx, gy] = s.spec.robot.goal;
            short += usize::from((gx - sx).hypot(gy - sy) < 3.5);
            assert!(n <= cfg.max_humans);
        }
        assert!(
            walls > 100 && holo > 30 && orca > 50 && empty > 5 && short > 25,
            "{walls} {holo} {orca} {empty} {short}"
        );
    }
}
