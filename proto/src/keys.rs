//! Every Zenoh key expression of the cluster (docs/wire.md), each built by one function here.
//!
//! Layout, under the prefix `socialstar/<run>`:
//!
//! | key                                   | what                                   | payload |
//! |---------------------------------------|----------------------------------------|---------|
//! | `socialstar/<run>/transitions/<worker>` | batches of transitions of one worker | binary `TransitionBatch` |
//! | `socialstar/<run>/episodes/<worker>`  | one summary per finished episode       | binary `EpisodeSummary` |
//! | `socialstar/<run>/rollouts/<worker>`  | PPO rollout segments of one worker     | binary `RolloutSegment` |
//! | `socialstar/<run>/weights/policy`     | the online network                     | binary `Weights` |
//! | `socialstar/<run>/weights/target`     | the target network                     | binary `Weights` |
//! | `socialstar/<run>/weights/average`    | the Polyak average (what checkpoints hold) | binary `Weights` |
//! | `socialstar/<run>/replay/sample`      | queryable: n transitions               | binary `SampleRequest` → `SampleReply` |
//! | `socialstar/<run>/replay/priorities`  | \|TD error\|s for prioritized replay   | binary `PriorityUpdate` |
//! | `socialstar/<run>/replay/demand`      | a learner's stream demand              | binary `StreamDemand` |
//! | `socialstar/<run>/replay/stream/<learner>` | batches streamed to one learner   | binary `SampleReply` |
//! | `socialstar/<run>/eval`               | queryable: an evaluation               | JSON `EvalRequest` → `EvalReply` |
//! | `socialstar/<run>/alive/<service>/<id>` | liveliness tokens                    | none |
//!
//! [`FAMILIES`] lists every key family with the functions that build it and who puts,
//! subscribes, queries, answers or holds tokens on it ([`Role`], [`Access`]): the one table
//! the secure profile's access control (`deploy/secure/acl.json5`) is tested against
//! (`tests/secure.rs` walks it), and a unit test fails when a key function is in no family.
//!
//! Names (`<run>`, `<worker>`, `<service>`, `<id>`) are checked once, where they enter a
//! service (its `--run` flag, its worker id), with [`check_name`]; the key functions then take
//! them as already checked and only `debug_assert!` it. A name that passed [`check_name`] holds
//! no `/` nor any of Zenoh's special characters (`*`, `$`, `?`, `#`), so it can neither add a
//! level to a key nor turn a key into a wildcard.
//!
//! The other direction, [`kind_of`], [`worker_of`] and [`run_of`], reads a received key. They
//! accept only keys of exactly the layout above and never allocate, so hostile or huge keys
//! cost little and map to the bounded label `unknown`.

use std::fmt;

/// The first level of every key.
pub const PREFIX: &str = "socialstar";

/// The run name a service uses when `--run` is not given.
pub const DEFAULT_RUN: &str = "default";

/// The longest run, worker, service or id name, in bytes.
pub const MAX_NAME_LEN: usize = 64;

/// The longest key [`kind_of`] looks into: the prefix plus at most four names and separators.
/// Longer keys cannot be ours and are `unknown` without being split.
pub const MAX_KEY_LEN: usize = PREFIX.len() + 4 * (MAX_NAME_LEN + 1);

/// Every label [`kind_of`] can return, e.g. to pre-register Prometheus label values.
pub const KINDS: [&str; 8] = ["transitions", "episodes", "rollouts", "weights", "replay", "eval", "alive", "unknown"];

/// What is wrong with a name; see [`KeyError`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameProblem {
    /// The name is empty.
    Empty,
    /// The name has `len` bytes, more than [`MAX_NAME_LEN`].
    TooLong { len: usize },
    /// The name holds `ch`, at byte `at`, outside `[A-Za-z0-9_.-]`.
    BadChar { ch: char, at: usize },
    /// The name is `.` or `..`, which would read as a path.
    Dots,
}

impl fmt::Display for NameProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "is empty"),
            Self::TooLong { len } => write!(f, "has {len} bytes, more than the {MAX_NAME_LEN} allowed"),
            Self::BadChar { ch, at } => {
                write!(f, "holds {ch:?} at byte {at}; only A-Z, a-z, 0-9, '_', '.' and '-' are allowed")
            }
            Self::Dots => write!(f, "is only dots, which would read as a path"),
        }
    }
}

/// A run, worker, service or id name that cannot be part of a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{kind} name {name:?} {problem}")]
pub struct KeyError {
    /// What the name names (`run`, `worker`, …), as the caller gave it.
    pub kind: String,
    /// The name, cut to its first [`MAX_NAME_LEN`] + 1 characters so that a huge one does not
    /// flood a log.
    pub name: String,
    /// What is wrong.
    pub problem: NameProblem,
}

/// Checks that `name` can stand for one level of a key: 1 to [`MAX_NAME_LEN`] bytes of
/// `[A-Za-z0-9_.-]`, and not `.` or `..`. `kind` says what the name is (`run`, `worker`,
/// `service`, `id`) and appears in the error.
pub fn check_name(kind: &str, name: &str) -> Result<(), KeyError> {
    match name_problem(name) {
        None => Ok(()),
        Some(problem) => {
            Err(KeyError { kind: kind.to_string(), name: name.chars().take(MAX_NAME_LEN + 1).collect(), problem })
        }
    }
}

fn name_problem(name: &str) -> Option<NameProblem> {
    if name.is_empty() {
        return Some(NameProblem::Empty);
    }
    if name.len() > MAX_NAME_LEN {
        return Some(NameProblem::TooLong { len: name.len() });
    }
    if let Some((at, ch)) =
        name.char_indices().find(|&(_, c)| !(c.is_ascii_alphanumeric() || c == '_' || c == '.' || c == '-'))
    {
        return Some(NameProblem::BadChar { ch, at });
    }
    if name == "." || name == ".." {
        return Some(NameProblem::Dots);
    }
    None
}

pub(crate) fn is_name(name: &str) -> bool {
    name_problem(name).is_none()
}

fn checked(names: &[&str]) -> bool {
    names.iter().all(|n| is_name(n))
}

/// `socialstar/<run>/transitions/<worker>`: where worker `worker` publishes its
/// `TransitionBatch`es. `run` and `worker` must have passed [`check_name`].
pub fn transitions(run: &str, worker: &str) -> String {
    debug_assert!(checked(&[run, worker]), "unchecked name in key: {run:?}, {worker:?}");
    format!("{PREFIX}/{run}/transitions/{worker}")
}

/// `socialstar/<run>/transitions/*`: the learner's subscription to every worker's batches.
/// `run` must have passed [`check_name`].
pub fn transitions_all(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/transitions/*")
}

/// `socialstar/<run>/episodes/<worker>`: where worker `worker` publishes one `EpisodeSummary`
/// per finished episode. `run` and `worker` must have passed [`check_name`].
pub fn episodes(run: &str, worker: &str) -> String {
    debug_assert!(checked(&[run, worker]), "unchecked name in key: {run:?}, {worker:?}");
    format!("{PREFIX}/{run}/episodes/{worker}")
}

/// `socialstar/<run>/episodes/*`: every worker's episode summaries. `run` must have passed
/// [`check_name`].
pub fn episodes_all(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/episodes/*")
}

/// `socialstar/<run>/rollouts/<worker>`: a worker's `RolloutSegment`s (PPO). Both names must
/// have passed [`check_name`].
pub fn rollouts(run: &str, worker: &str) -> String {
    debug_assert!(checked(&[run, worker]), "unchecked name in key: {run:?}, {worker:?}");
    format!("{PREFIX}/{run}/rollouts/{worker}")
}

/// `socialstar/<run>/rollouts/*`: every worker's rollout segments. `run` must have passed
/// [`check_name`].
pub fn rollouts_all(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/rollouts/*")
}

/// `socialstar/<run>/weights/policy`: the online network's `Weights`, published by the learner.
/// `run` must have passed [`check_name`].
pub fn weights_policy(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/weights/policy")
}

/// `socialstar/<run>/weights/target`: the target network's `Weights`. `run` must have passed
/// [`check_name`].
pub fn weights_target(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/weights/target")
}

/// `socialstar/<run>/weights/average`: the Polyak average of the online network, as the
/// checkpoints hold it, published with each checkpoint. `run` must have passed [`check_name`].
pub fn weights_average(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/weights/average")
}

/// `socialstar/<run>/weights/*`: every network's weights. `run` must have passed [`check_name`].
pub fn weights_all(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/weights/*")
}

/// `socialstar/<run>/replay/sample`: the replay memory's queryable; a `SampleRequest` asks for
/// n transitions, a `SampleReply` carries them. `run` must have passed [`check_name`].
pub fn replay_sample(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/replay/sample")
}

/// `socialstar/<run>/replay/priorities`: the learner's `PriorityUpdate`s for prioritized replay.
/// `run` must have passed [`check_name`].
pub fn replay_priorities(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/replay/priorities")
}

/// `socialstar/<run>/replay/demand`: learners' `StreamDemand`s (stream serving). `run` must
/// have passed [`check_name`].
pub fn replay_demand(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/replay/demand")
}

/// `socialstar/<run>/replay/stream/<learner>`: the batches the replay streams to one learner
/// (`SampleReply`s). Both names must have passed [`check_name`].
pub fn replay_stream(run: &str, learner: &str) -> String {
    debug_assert!(checked(&[run, learner]), "unchecked name in key: {run:?}, {learner:?}");
    format!("{PREFIX}/{run}/replay/stream/{learner}")
}

/// `socialstar/<run>/eval`: the evaluator's queryable, JSON both ways (`EvalRequest`,
/// `EvalReply`). `run` must have passed [`check_name`].
pub fn eval(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/eval")
}

/// `socialstar/<run>/alive/<service>/<id>`: the liveliness token of instance `id` of `service`
/// (`learner`, `worker`, `evaluator`, …). All three names must have passed [`check_name`].
pub fn alive(run: &str, service: &str, id: &str) -> String {
    debug_assert!(checked(&[run, service, id]), "unchecked name in key: {run:?}, {service:?}, {id:?}");
    format!("{PREFIX}/{run}/alive/{service}/{id}")
}

/// `socialstar/<run>/alive/<service>/*`: the tokens of every instance of `service`. Both names
/// must have passed [`check_name`].
pub fn alive_service(run: &str, service: &str) -> String {
    debug_assert!(checked(&[run, service]), "unchecked name in key: {run:?}, {service:?}");
    format!("{PREFIX}/{run}/alive/{service}/*")
}

/// `socialstar/<run>/alive/**`: every liveliness token of the run. `run` must have passed
/// [`check_name`].
pub fn alive_all(run: &str) -> String {
    debug_assert!(checked(&[run]), "unchecked name in key: {run:?}");
    format!("{PREFIX}/{run}/alive/**")
}

// ---------------------------------------------------------------------------------------------
// Who uses which key: the table the secure profile's ACL is checked against

/// A party of the cluster as the secure profile's access control sees it
/// (`deploy/secure/acl.json5`): each is a Zenoh user with a client certificate of the same
/// name, except that every worker replica has an identity of its own (`worker-<k>`) and
/// [`Role::Router`] is the router's own in-process session, which its ACL does not filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// The router's own session (`socialstar router` counts the workers' tokens).
    Router,
    /// A simulator worker.
    Worker,
    /// The DDQN learner.
    Learner,
    /// The replay memory.
    Replay,
    /// The evaluator.
    Evaluator,
    /// A person or tool outside the cluster: `socialstar query`, a dashboard, a training
    /// monitor such as `socialstar train`'s progress line. Only asks and watches.
    Operator,
}

impl Role {
    /// Every role, in a fixed order.
    pub const ALL: [Role; 6] =
        [Role::Router, Role::Worker, Role::Learner, Role::Replay, Role::Evaluator, Role::Operator];

    /// The role's name: its Zenoh user and certificate name in the secure profile (a worker's
    /// identities are `worker-<k>`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Router => "router",
            Role::Worker => "worker",
            Role::Learner => "learner",
            Role::Replay => "replay",
            Role::Evaluator => "evaluator",
            Role::Operator => "operator",
        }
    }
}

/// What a role does with the keys of a family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Access {
    /// Publishes samples (a put).
    Put,
    /// Declares a subscriber and receives what is put.
    Subscribe,
    /// Sends queries and receives the replies.
    Query,
    /// Declares a queryable and replies to the queries.
    Answer,
    /// Declares a liveliness token.
    Token,
    /// Declares a liveliness subscriber, which sees tokens appear and vanish.
    WatchTokens,
}

impl Access {
    /// Whether this access sends something a party of the other kind receives (put, answer,
    /// token), rather than receiving it.
    pub fn sends(self) -> bool {
        matches!(self, Access::Put | Access::Answer | Access::Token)
    }
}

/// One family of keys: its layout, the functions that build its keys, and who uses them how.
/// [`FAMILIES`] lists them all; `tests/secure.rs` walks it against the router's ACL, so a key
/// without an ACL rule fails that test, and a unit test below fails when a key function of
/// this module is in no family.
#[derive(Debug, Clone, Copy)]
pub struct KeyFamily {
    /// The layout, `<...>` standing for a name, e.g. `socialstar/<run>/transitions/<worker>`.
    pub layout: &'static str,
    /// The functions of this module that build keys of the family: the key itself and the
    /// wildcards that match it.
    pub builders: &'static [&'static str],
    /// A concrete key of the family for `run`, whose variable level (if it has one) is
    /// `name`; both must pass [`check_name`].
    pub key: fn(run: &str, name: &str) -> String,
    /// The variable level is the sender's own name: a worker publishes and declares its token
    /// under its own id, and the secure profile allows each worker identity only its own.
    pub own_name: bool,
    /// Every use of the family by a party of the cluster.
    pub uses: &'static [(Role, Access)],
}

impl KeyFamily {
    /// Whether `role` has `access` to this family.
    pub fn allows(&self, role: Role, access: Access) -> bool {
        self.uses.contains(&(role, access))
    }
}

/// Every key family of the cluster and who uses it (docs/wire.md's key table).
pub const FAMILIES: &[KeyFamily] = &[
    KeyFamily {
        layout: "socialstar/<run>/transitions/<worker>",
        builders: &["transitions", "transitions_all"],
        key: |run, worker| transitions(run, worker),
        own_name: true,
        uses: &[(Role::Worker, Access::Put), (Role::Replay, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/episodes/<worker>",
        builders: &["episodes", "episodes_all"],
        key: |run, worker| episodes(run, worker),
        own_name: true,
        uses: &[(Role::Worker, Access::Put), (Role::Operator, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/rollouts/<worker>",
        builders: &["rollouts", "rollouts_all"],
        key: |run, worker| rollouts(run, worker),
        own_name: true,
        uses: &[(Role::Worker, Access::Put), (Role::Learner, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/weights/policy",
        builders: &["weights_policy", "weights_all"],
        key: |run, _| weights_policy(run),
        own_name: false,
        uses: &[
            (Role::Learner, Access::Put),
            (Role::Worker, Access::Subscribe),
            (Role::Evaluator, Access::Subscribe),
            (Role::Operator, Access::Subscribe),
        ],
    },
    KeyFamily {
        layout: "socialstar/<run>/weights/target",
        builders: &["weights_target", "weights_all"],
        key: |run, _| weights_target(run),
        own_name: false,
        uses: &[(Role::Learner, Access::Put), (Role::Operator, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/weights/average",
        builders: &["weights_average", "weights_all"],
        key: |run, _| weights_average(run),
        own_name: false,
        uses: &[
            (Role::Learner, Access::Put),
            (Role::Evaluator, Access::Subscribe),
            (Role::Operator, Access::Subscribe),
        ],
    },
    KeyFamily {
        layout: "socialstar/<run>/replay/sample",
        builders: &["replay_sample"],
        key: |run, _| replay_sample(run),
        own_name: false,
        uses: &[(Role::Replay, Access::Answer), (Role::Learner, Access::Query)],
    },
    KeyFamily {
        layout: "socialstar/<run>/replay/priorities",
        builders: &["replay_priorities"],
        key: |run, _| replay_priorities(run),
        own_name: false,
        uses: &[(Role::Learner, Access::Put), (Role::Replay, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/replay/demand",
        builders: &["replay_demand"],
        key: |run, _| replay_demand(run),
        own_name: false,
        uses: &[(Role::Learner, Access::Put), (Role::Replay, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/replay/stream/<learner>",
        builders: &["replay_stream"],
        key: |run, learner| replay_stream(run, learner),
        own_name: false,
        uses: &[(Role::Replay, Access::Put), (Role::Learner, Access::Subscribe)],
    },
    KeyFamily {
        layout: "socialstar/<run>/eval",
        builders: &["eval"],
        key: |run, _| eval(run),
        own_name: false,
        uses: &[(Role::Evaluator, Access::Answer), (Role::Operator, Access::Query)],
    },
    KeyFamily {
        layout: "socialstar/<run>/alive/worker/<worker>",
        builders: &["alive", "alive_service", "alive_all"],
        key: |run, worker| alive(run, "worker", worker),
        own_name: true,
        uses: &[
            (Role::Worker, Access::Token),
            (Role::Router, Access::WatchTokens),
            (Role::Operator, Access::WatchTokens),
        ],
    },
    KeyFamily {
        layout: "socialstar/<run>/alive/learner/<id>",
        builders: &["alive", "alive_service", "alive_all"],
        key: |run, id| alive(run, "learner", id),
        own_name: false,
        uses: &[(Role::Learner, Access::Token), (Role::Operator, Access::WatchTokens)],
    },
    KeyFamily {
        layout: "socialstar/<run>/alive/replay/<id>",
        builders: &["alive", "alive_service", "alive_all"],
        key: |run, id| alive(run, "replay", id),
        own_name: false,
        uses: &[(Role::Replay, Access::Token), (Role::Operator, Access::WatchTokens)],
    },
    KeyFamily {
        layout: "socialstar/<run>/alive/evaluator/<id>",
        builders: &["alive", "alive_service", "alive_all"],
        key: |run, id| alive(run, "evaluator", id),
        own_name: false,
        uses: &[(Role::Evaluator, Access::Token), (Role::Operator, Access::WatchTokens)],
    },
];

/// A received key, taken apart.
struct Parsed<'a> {
    run: &'a str,
    kind: &'static str,
    worker: Option<&'a str>,
}

fn parse(key: &str) -> Option<Parsed<'_>> {
    if key.len() > MAX_KEY_LEN {
        return None;
    }
    let mut levels = key.split('/');
    if levels.next()? != PREFIX {
        return None;
    }
    let run = levels.next().filter(|r| is_name(r))?;
    let kind = levels.next()?;
    let (a, b) = (levels.next(), levels.next());
    if levels.next().is_some() {
        return None;
    }
    let (kind, worker) = match (kind, a, b) {
        ("transitions", Some(w), None) if is_name(w) => ("transitions", Some(w)),
        ("episodes", Some(w), None) if is_name(w) => ("episodes", Some(w)),
        ("rollouts", Some(w), None) if is_name(w) => ("rollouts", Some(w)),
        ("weights", Some("policy" | "target" | "average"), None) => ("weights", None),
        ("replay", Some("sample" | "priorities" | "demand"), None) => ("replay", None),
        ("replay", Some("stream"), Some(l)) if is_name(l) => ("replay", None),
        ("eval", None, None) => ("eval", None),
        ("alive", Some(s), Some(id)) if is_name(s) && is_name(id) => ("alive", None),
        _ => return None,
    };
    Some(Parsed { run, kind, worker })
}

/// The kind of a received key, one of [`KINDS`]: `transitions`, `episodes`, `rollouts`, `weights`,
/// `replay`, `eval`, `alive`, or `unknown` for anything not of exactly our layout (wildcards,
/// extra levels, bad names, keys longer than [`MAX_KEY_LEN`]). Bounded, so fit for a
/// Prometheus label.
pub fn kind_of(key: &str) -> &'static str {
    parse(key).map_or("unknown", |p| p.kind)
}

/// The worker id of a `transitions`, `episodes` or `rollouts` key, `None` for any other key.
pub fn worker_of(key: &str) -> Option<&str> {
    parse(key).and_then(|p| p.worker)
}

/// The run name of any key of our layout, `None` for any other key.
pub fn run_of(key: &str) -> Option<&str> {
    parse(key).map(|p| p.run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_exact() {
        assert_eq!(transitions("default", "w1"), "socialstar/default/transitions/w1");
        assert_eq!(transitions_all("default"), "socialstar/default/transitions/*");
        assert_eq!(episodes("default", "w1"), "socialstar/default/episodes/w1");
        assert_eq!(episodes_all("default"), "socialstar/default/episodes/*");
        assert_eq!(rollouts("default", "w1"), "socialstar/default/rollouts/w1");
        assert_eq!(rollouts_all("default"), "socialstar/default/rollouts/*");
        assert_eq!((kind_of(&rollouts("r", "w1")), worker_of(&rollouts("r", "w1"))), ("rollouts", Some("w1")));
        assert_eq!(weights_policy("default"), "socialstar/default/weights/policy");
        assert_eq!(weights_target("default"), "socialstar/default/weights/target");
        assert_eq!(weights_average("default"), "socialstar/default/weights/average");
        assert_eq!(replay_priorities("default"), "socialstar/default/replay/priorities");
        assert_eq!(replay_demand("default"), "socialstar/default/replay/demand");
        assert_eq!(replay_stream("default", "l1"), "socialstar/default/replay/stream/l1");
        for k in [replay_priorities("r"), replay_demand("r"), replay_stream("r", "l1")] {
            assert_eq!(kind_of(&k), "replay");
        }
        assert_eq!(weights_all("default"), "socialstar/default/weights/*");
        assert_eq!(replay_sample("default"), "socialstar/default/replay/sample");
        assert_eq!(eval("default"), "socialstar/default/eval");
        assert_eq!(alive("default", "worker", "w1"), "socialstar/default/alive/worker/w1");
        assert_eq!(alive_service("default", "worker"), "socialstar/default/alive/worker/*");
        assert_eq!(alive_all("default"), "socialstar/default/alive/**");
        assert_eq!(transitions(DEFAULT_RUN, "w1"), transitions("default", "w1"));
    }

    #[test]
    fn every_built_key_has_its_kind() {
        let run = "exp-3.a_b";
        assert_eq!(kind_of(&transitions(run, "w1")), "transitions");
        assert_eq!(kind_of(&episodes(run, "w1")), "episodes");
        assert_eq!(kind_of(&weights_policy(run)), "weights");
        assert_eq!(kind_of(&weights_target(run)), "weights");
        assert_eq!(kind_of(&weights_average(run)), "weights");
        assert_eq!(kind_of(&replay_sample(run)), "replay");
        assert_eq!(kind_of(&eval(run)), "eval");
        assert_eq!(kind_of(&alive(run, "learner", "0")), "alive");
        assert_eq!(worker_of(&transitions(run, "w1")), Some("w1"));
        assert_eq!(worker_of(&episodes(run, "w-7")), Some("w-7"));
        assert_eq!(worker_of(&weights_policy(run)), None);
        assert_eq!(worker_of(&alive(run, "worker", "w1")), None);
        assert_eq!(run_of(&eval(run)), Some(run));
        assert_eq!(run_of("elsewhere/eval"), None);
    }

    /// The key functions of this module: every `pub fn` above the tests that returns a key.
    fn key_builders() -> Vec<&'static str> {
        let source = include_str!("keys.rs");
        let code = &source[..source.find("#[cfg(test)]").expect("the tests module")];
        code.lines()
            .filter_map(|l| l.trim_start().strip_prefix("pub fn "))
            .filter(|l| l.contains("-> String"))
            .filter_map(|l| l.split('(').next())
            .collect()
    }

    #[test]
    fn every_key_function_is_in_a_family() {
        let builders = key_builders();
        // The scan itself: it sees the functions it must (a change of layout would blind it).
        for f in ["transitions", "transitions_all", "weights_policy", "replay_stream", "eval", "alive_all"] {
            assert!(builders.contains(&f), "the scan missed {f}: {builders:?}");
        }
        for b in &builders {
            assert!(
                FAMILIES.iter().any(|f| f.builders.contains(b)),
                "keys::{b} builds a key that no entry of keys::FAMILIES describes: add one (who puts, \
                 subscribes, queries, answers), and the ACL rules tests/secure.rs will then ask for"
            );
        }
        for f in FAMILIES {
            for b in f.builders {
                assert!(builders.contains(b), "{}: keys::{b} is not a key function of this module", f.layout);
            }
        }
    }

    #[test]
    fn families_are_exact_and_used_both_ways() {
        let run = "r1";
        let mut layouts = std::collections::HashSet::new();
        for f in FAMILIES {
            assert!(layouts.insert(f.layout), "{} is listed twice", f.layout);
            let key = (f.key)(run, "n1");
            assert_ne!(kind_of(&key), "unknown", "{}: {key} does not parse", f.layout);
            assert_eq!(run_of(&key), Some(run));
            // The key is the layout with its names filled in.
            let mut levels = f.layout.split('/').zip(key.split('/'));
            assert!(levels.all(|(l, k)| if l == "<run>" {
                k == run
            } else if l.starts_with('<') {
                k == "n1"
            } else {
                l == k
            }));
            assert_eq!(f.layout.split('/').count(), key.split('/').count(), "{}: {key}", f.layout);
            if f.own_name {
                assert!(key.ends_with("/n1"), "{}: the own name is the last level", f.layout);
            }
            // Someone sends on it and someone receives: the ACL walk has something to observe.
            assert!(f.uses.iter().any(|(_, a)| a.sends()), "{}: nobody sends", f.layout);
            assert!(f.uses.iter().any(|(_, a)| !a.sends()), "{}: nobody receives", f.layout);
            let pairs = [
                (Access::Put, Access::Subscribe),
                (Access::Answer, Access::Query),
                (Access::Token, Access::WatchTokens),
            ];
            for (role, access) in f.uses {
                let partner = pairs.iter().find_map(|&(s, r)| {
                    if s == *access {
                        Some(r)
                    } else if r == *access {
                        Some(s)
                    } else {
                        None
                    }
                });
                let partner = partner.expect("every access has a partner");
                assert!(
                    f.uses.iter().any(|(_, a)| *a == partner),
                    "{}: {role:?} has {access:?}, but nobody has {partner:?}",
                    f.layout
                );
            }
        }
        // Every kind kind_of knows has a family (but `unknown`).
        for kind in KINDS.iter().filter(|k| **k != "unknown") {
            assert!(FAMILIES.iter().any(|f| kind_of(&(f.key)(run, "n1")) == *kind), "no family of kind {kind}");
        }
    }

    #[test]
    fn hostile_keys_are_unknown() {
        let long = format!("socialstar/default/transitions/{}", "w".repeat(100_000));
        let deep = format!("socialstar/default/transitions/w1{}", "/x".repeat(10_000));
        let hostile = [
            "socialstar/x/../../weights/policy",
            "socialstar/../weights/policy",
            "socialstar/./eval",
            "socialstar/default/transitions/*",
            "socialstar/default/transitions/**",
            "socialstar/default/transitions/w1/extra",
            "socialstar/default/transitions/",
            "socialstar/default/transitions",
            "socialstar/default/weights/other",
            "socialstar/default/weights/policy/",
            "socialstar/default/eval/x",
            "socialstar/default/alive/worker",
            "socialstar/default/alive/worker/$*",
            "socialstar//eval",
            "socialstar/default/",
            "socialstar",
            "",
            "/",
            "SOCIALSTAR/default/eval",
            "other/default/eval",
            "socialstar/dé/eval",
            "socialstar/default/transitions/w?1",
            "socialstar/default/transitions/w#1",
            long.as_str(),
            deep.as_str(),
        ];
        for key in hostile {
            let kind = kind_of(key);
            assert_eq!(kind, "unknown", "{:?}", &key[..key.len().min(80)]);
            assert!(KINDS.contains(&kind));
            assert_eq!(worker_of(key), None);
        }
    }

    #[test]
    fn check_name_accepts_the_alphabet() {
        assert_eq!(check_name("run", "default"), Ok(()));
        assert_eq!(check_name("run", "A-z_0.9"), Ok(()));
        assert_eq!(check_name("worker", &"w".repeat(64)), Ok(()));
        assert_eq!(check_name("worker", "..."), Ok(()));
    }

    #[test]
    fn check_name_rejects_and_says_why() {
        for (name, problem) in [
            ("", NameProblem::Empty),
            ("a/b", NameProblem::BadChar { ch: '/', at: 1 }),
            ("*", NameProblem::BadChar { ch: '*', at: 0 }),
            ("a$", NameProblem::BadChar { ch: '$', at: 1 }),
            ("a?", NameProblem::BadChar { ch: '?', at: 1 }),
            ("#a", NameProblem::BadChar { ch: '#', at: 0 }),
            ("a b", NameProblem::BadChar { ch: ' ', at: 1 }),
            ("é", NameProblem::BadChar { ch: 'é', at: 0 }),
            ("..", NameProblem::Dots),
            (".", NameProblem::Dots),
        ] {
            let err = check_name("worker", name).err();
            assert_eq!(err.map(|e| e.problem), Some(problem), "{name:?}");
        }
        let long = "w".repeat(65);
        let err = check_name("run", &long).err();
        assert_eq!(err.as_ref().map(|e| e.problem), Some(NameProblem::TooLong { len: 65 }));
        let msg = err.map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.starts_with("run name \"www"), "{msg}");
        assert!(msg.contains("65 bytes"), "{msg}");
        let msg = check_name("worker", "a/b").err().map(|e| e.to_string()).unwrap_or_default();
        assert_eq!(msg, "worker name \"a/b\" holds '/' at byte 1; only A-Z, a-z, 0-9, '_', '.' and '-' are allowed");
        let huge = "x".repeat(1 << 20);
        let shown = check_name("run", &huge).err().map(|e| e.name.len());
        assert_eq!(shown, Some(MAX_NAME_LEN + 1));
    }
}
