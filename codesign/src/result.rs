//! What a finished co-design run records in `result.json`: the inputs of
//! every report (RQ1 table, RQ2 decomposition, RQ3 ratio, the plots).

use serde::{Deserialize, Serialize};

use crate::decomposition::{Decomposition, FourEvaluations};
use crate::falls::FallSet;
use crate::finetune::FinetuneRecord;
use crate::search::SearchProgress;

/// One design-space parameter of the best morphology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParameterValue {
    /// Parameter name (`thigh.scale_z`, `knee.stiffness`, ...).
    pub name: String,
    /// Value of the initial design (the centre of the box).
    pub initial: f64,
    /// Value of the optimised morphology.
    pub optimised: f64,
    /// Lowest value of its design-space range (`None`: an earlier version's run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub low: Option<f64>,
    /// Highest value of its design-space range (`None`: an earlier version's run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub high: Option<f64>,
}

/// One iteration's scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationSummary {
    /// Iteration index i.
    pub iteration: usize,
    /// Best score in the buffer after the update.
    pub best: f64,
    /// Mean score of the buffer after the update.
    pub buffer_mean: f64,
    /// Scores of this iteration's new samples.
    pub samples: Vec<f64>,
    /// The falls this iteration's scores are on (`None`: an earlier version's run).
    #[serde(default)]
    pub search_falls: Option<FallSet>,
    /// What this iteration's finetuning did and whether its policy was kept.
    #[serde(default)]
    pub finetune: Option<FinetuneRecord>,
}

/// Every fall set of a run: which falls each score is on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunFalls {
    /// Search falls of each iteration.
    pub search: Vec<FallSet>,
    /// Guard falls of each iteration (empty unless `accept = "if_better"`).
    pub guard: Vec<FallSet>,
    /// The held-out falls of the four final evaluations.
    pub held_out: FallSet,
    /// The falls ψN was selected on (`None`: the buffer's best was taken).
    #[serde(default)]
    pub selection: Option<FallSet>,
    /// Seed of the env's training pool of falls, which finetuning draws from.
    pub training_pool_seed: u64,
    /// Size of that pool.
    pub training_pool_size: u64,
}

/// The result of one co-design run on one robot with one searcher.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Robot name.
    pub robot: String,
    /// Searcher kind.
    pub searcher: String,
    /// Whether the policy was finetuned (false: the RQ3 ablation).
    pub finetune: bool,
    /// The acceptance rule of finetuned policies (`always`, `if_better`).
    #[serde(default = "always")]
    pub accept: String,
    /// Preset name.
    pub preset: String,
    /// Seed.
    pub seed: u64,
    /// Episode length used (s).
    pub episode_seconds: f64,
    /// N_i.
    pub iterations: usize,
    /// Number of falls of the final evaluations.
    pub final_episodes: usize,
    /// J(π0|πN, ψ0|ψN) over the final evaluation falls.
    pub evaluations: FourEvaluations,
    /// Success rates in the same four cases.
    pub success: FourEvaluations,
    /// ΔJ split into control and morphology.
    pub decomposition: Decomposition,
    /// Content hash of the best morphology.
    pub best_hash: String,
    /// Its parameters against the initial design's.
    pub parameters: Vec<ParameterValue>,
    /// Per-iteration scores.
    pub curve: Vec<IterationSummary>,
    /// The best morphology's last in-loop score: J(π_{N−1}, ψN) over the last
    /// iteration's `eval_episodes` search falls (compare with the held-out
    /// J(π0, ψN) and J(πN, ψN) over `final_episodes`).
    #[serde(default = "nan")]
    pub in_loop_best: f64,
    /// Selection scores under πN of ψ0 (first) and the final buffer's
    /// members (empty: ψN is the buffer's best).
    #[serde(default)]
    pub selection: Vec<f64>,
    /// The margin each buffer member's paired gain over ψ0 had to clear on
    /// the selection falls (`select_z` standard errors), in `selection`'s
    /// order less ψ0 (empty: an earlier version's run, or no selection).
    #[serde(default)]
    pub selection_margins: Vec<f64>,
    /// `select_z` of the run (0 in an earlier version's: the best mean).
    #[serde(default)]
    pub select_z: f64,
    /// Falls per in-loop evaluation.
    #[serde(default)]
    pub eval_episodes: usize,
    /// Which falls each score is on (`None`: an earlier version's run).
    #[serde(default)]
    pub falls: Option<RunFalls>,
    /// How many generations or model updates the searcher made.
    #[serde(default)]
    pub search_progress: Option<SearchProgress>,
    /// Each held-out fall's return in the four final evaluations, in fall
    /// order (`None`: an earlier version's run). The report's get-up media
    /// pick their falls from them ([`crate::report::showcase_falls`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out_returns: Option<HeldOutReturns>,
    /// The final finetuning of πN on ψN (`[final_finetune]`), before the
    /// final evaluations: `accepted` when its policy is the πN they score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_finetune: Option<FinetuneRecord>,
    /// Wall time of the run (s).
    pub wall_seconds: f64,
}

/// The per-fall returns behind [`RunResult::evaluations`], one list per
/// case, in the order of the held-out falls (fall `k` is episode `k` of
/// `robocraft eval --seed <held-out seed>`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeldOutReturns {
    /// J(π0, ψ0) per fall.
    pub pi0_psi0: Vec<f64>,
    /// J(π0, ψN) per fall.
    pub pi0_psin: Vec<f64>,
    /// J(πN, ψ0) per fall.
    pub pin_psi0: Vec<f64>,
    /// J(πN, ψN) per fall.
    pub pin_psin: Vec<f64>,
}

fn always() -> String {
    "always".into()
}

fn nan() -> f64 {
    f64::NAN
}

impl RunResult {
    /// Base: J(π0, ψ0).
    pub fn base(&self) -> f64 {
        self.evaluations.pi0_psi0
    }

    /// Final: J(πN, ψN) (πN = π0 without finetuning).
    pub fn final_score(&self) -> f64 {
        self.evaluations.pin_psin
    }

    /// Relative gain of the final over the base, in percent.
    pub fn gain_percent(&self) -> f64 {
        100.0 * (self.final_score() - self.base()) / self.base().abs().max(1e-9)
    }
}
