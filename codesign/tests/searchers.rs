//! Tests of the morphology searchers (issue 6). All runs are seeded; every
//! optimisation test states its evaluation budget. Searchers maximise, so
//! they are fed the negated test functions ([`TestFunction::score`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use robocraft_codesign::search::test_functions::{BRANIN_MIN, HARTMANN6_MIN, TestFunction};
use robocraft_codesign::search::{
    BayesOptConfig, CmaEs, CmaEsConfig, EvolutionaryConfig, EvolutionarySearcher, RlConfig,
    SearchError, Searcher, SearcherConfig, SearcherKind, SearcherState, make_searcher,
};

/// Runs `searcher` on `f` for `budget` evaluations in batches of `batch`;
/// returns the best (lowest) true value evaluated.
fn minimise(searcher: &mut dyn Searcher, f: TestFunction, budget: usize, batch: usize) -> f64 {
    let mut best = f64::INFINITY;
    let mut used = 0;
    while used < budget {
        let n = batch.min(budget - used);
        let xs = searcher.ask(n).unwrap();
        assert_eq!(xs.len(), n);
        let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
        for x in &xs {
            best = best.min(f.value(x));
        }
        searcher.tell(&xs, &scores).unwrap();
        used += n;
    }
    best
}

fn searcher(kind: SearcherKind, dim: usize, seed: u64) -> Box<dyn Searcher> {
    make_searcher(kind, dim, seed, &SearcherConfig::default()).unwrap()
}

fn assert_in_box(xs: &[Vec<f64>], dim: usize, who: &str) {
    for (i, x) in xs.iter().enumerate() {
        assert_eq!(x.len(), dim, "{who}: candidate {i} has the wrong dimension");
        for (j, v) in x.iter().enumerate() {
            assert!(
                v.is_finite() && (0.0..=1.0).contains(v),
                "{who}: candidate {i} coordinate {j} = {v} is outside [0, 1]"
            );
        }
    }
}

// ---------------------------------------------------------------- CMA-ES

/// CMA-ES (paper settings: centre start, σ0 = 0.3, λ = 10 for n = 10) on the
/// 10-D shifted sphere reaches f < 1e-8 within 3000 evaluations.
#[test]
fn cmaes_sphere_10d_below_1e_8_in_3000_evaluations() {
    let f = TestFunction::Sphere { dim: 10 };
    let mut s = CmaEs::new(10, 1, CmaEsConfig::default()).unwrap();
    let lambda = s.params().lambda;
    assert_eq!(lambda, 10);
    let best = minimise(&mut s, f, 3000, lambda);
    assert!(
        best < 1e-8,
        "CMA-ES sphere-10 best f = {best:e} after 3000 evaluations"
    );
}

/// CMA-ES on the 10-D Rosenbrock function reaches f < 1e-6 within 20000 evaluations.
#[test]
fn cmaes_rosenbrock_10d_below_1e_6_in_20000_evaluations() {
    let f = TestFunction::Rosenbrock { dim: 10 };
    let mut s = CmaEs::new(10, 1, CmaEsConfig::default()).unwrap();
    let lambda = s.params().lambda;
    let best = minimise(&mut s, f, 20_000, lambda);
    assert!(
        best < 1e-6,
        "CMA-ES Rosenbrock-10 best f = {best:e} after 20000 evaluations"
    );
}

/// CMA-ES asked in chunks that are not its population size still updates
/// once per λ told pairs.
#[test]
fn cmaes_handles_asks_of_any_size() {
    let f = TestFunction::Sphere { dim: 4 };
    let mut s = CmaEs::new(4, 3, CmaEsConfig::default()).unwrap();
    let lambda = s.params().lambda;
    let mut told = 0;
    for n in [1, 3, 7, 2, 11, 5] {
        let xs = s.ask(n).unwrap();
        let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
        s.tell(&xs, &scores).unwrap();
        told += n;
        assert_eq!(s.generation(), told / lambda, "after {told} told pairs");
    }
}

// ---------------------------------------------------------------- BO

fn bo_config_fitted() -> SearcherConfig {
    let bo = BayesOptConfig {
        fit_hyperparameters: true,
        ..BayesOptConfig::default()
    };
    SearcherConfig::default()
        .with(SearcherKind::BO, &bo)
        .unwrap()
}

/// BO (10 random initial points, EI, length scale fitted by marginal
/// likelihood) gets within 0.05 of Branin's minimum within 40 evaluations.
#[test]
fn bo_branin_within_0_05_in_40_evaluations() {
    let f = TestFunction::Branin;
    let mut s = make_searcher(SearcherKind::BO, 2, 1, &bo_config_fitted()).unwrap();
    let best = minimise(s.as_mut(), f, 40, 1);
    assert!(
        best - BRANIN_MIN < 0.05,
        "BO Branin best f = {best} (minimum {BRANIN_MIN}) after 40 evaluations"
    );
}

/// BO gets within 0.3 of Hartmann-6's minimum within 100 evaluations.
#[test]
fn bo_hartmann6_within_0_3_in_100_evaluations() {
    let f = TestFunction::Hartmann6;
    let mut s = make_searcher(SearcherKind::BO, 6, 1, &bo_config_fitted()).unwrap();
    let best = minimise(s.as_mut(), f, 100, 1);
    assert!(
        best - HARTMANN6_MIN < 0.3,
        "BO Hartmann-6 best f = {best} (minimum {HARTMANN6_MIN}) after 100 evaluations"
    );
}

/// Constant-liar batches: a batch of 5 from BO has 5 distinct points.
#[test]
fn bo_batches_are_spread_by_the_constant_liar() {
    let f = TestFunction::Branin;
    let mut s = searcher(SearcherKind::BO, 2, 2);
    minimise(s.as_mut(), f, 15, 5);
    let xs = s.ask(5).unwrap();
    for i in 0..5 {
        for j in 0..i {
            let d: f64 = xs[i].iter().zip(&xs[j]).map(|(a, b)| (a - b).powi(2)).sum();
            assert!(d.sqrt() > 1e-4, "batch points {i} and {j} coincide: {xs:?}");
        }
    }
}

// ---------------------------------------------------------------- evolutionary

/// Evolutionary search (paper settings, asked 10 at a time, so not in whole
/// generations) never loses its population's best, and within 3000
/// evaluations improves the 10-D sphere 100-fold over its initial population.
#[test]
fn evo_elitism_is_monotone_and_improves_sphere_100x_in_3000_evaluations() {
    let f = TestFunction::Sphere { dim: 10 };
    let mut s = EvolutionarySearcher::new(10, 1, EvolutionaryConfig::default()).unwrap();
    let mut initial_best = None;
    let mut last_pop_best = f64::NEG_INFINITY;
    let mut used = 0;
    while used < 3000 {
        let xs = s.ask(10).unwrap();
        let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
        s.tell(&xs, &scores).unwrap();
        used += 10;
        if let Some(pb) = s.population_best() {
            assert!(
                pb >= last_pop_best,
                "population best fell from {last_pop_best} to {pb} at generation {}",
                s.generation()
            );
            last_pop_best = pb;
            initial_best.get_or_insert(-pb);
        }
    }
    let initial = initial_best.unwrap();
    let fin = -s.best().unwrap().1;
    assert!(
        fin * 100.0 <= initial,
        "sphere-10: initial population best f = {initial}, after 3000 evaluations {fin} (want 100x)"
    );
    assert!(s.generation() > 50, "only {} generations", s.generation());
}

// ---------------------------------------------------------------- RL

/// The RL searcher beats uniform random search on the 10-D sphere at 1000
/// evaluations (median over 5 seeds of the best value found).
#[test]
fn rl_beats_random_search_on_sphere_10d_at_1000_evaluations() {
    let f = TestFunction::Sphere { dim: 10 };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut rl = Vec::new();
    let mut random = Vec::new();
    for seed in 0..5 {
        let mut s = searcher(SearcherKind::RL, 10, seed);
        rl.push(minimise(s.as_mut(), f, 1000, 10));
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let best = (0..1000)
            .map(|_| f.value(&(0..10).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
            .fold(f64::INFINITY, f64::min);
        random.push(best);
    }
    let (m_rl, m_rand) = (median(rl.clone()), median(random.clone()));
    assert!(
        m_rl < m_rand,
        "RL median best {m_rl} (runs {rl:?}) vs random search {m_rand} (runs {random:?})"
    );
}

// ---------------------------------------------------------------- all searchers

/// Every searcher keeps every candidate in the box, for several dimensions
/// and ask sizes, with a score that pulls towards a corner.
#[test]
fn every_searcher_keeps_candidates_in_the_box() {
    for kind in SearcherKind::all() {
        for dim in [1, 3, 12] {
            let mut s = searcher(kind, dim, 5);
            assert_eq!(s.dim(), dim);
            assert!(s.ask(0).unwrap().is_empty());
            for n in [1, 7, 23, 60, 4] {
                let xs = s.ask(n).unwrap();
                assert_eq!(xs.len(), n);
                assert_in_box(&xs, dim, &format!("{kind} d={dim}"));
                // Maximised at the corner (1, 0, 1, 0, ...): candidates press on the bounds.
                let scores: Vec<f64> = xs
                    .iter()
                    .map(|x| {
                        x.iter()
                            .enumerate()
                            .map(|(i, v)| if i % 2 == 0 { 10.0 * v } else { -10.0 * v })
                            .sum()
                    })
                    .collect();
                s.tell(&xs, &scores).unwrap();
            }
        }
    }
}

/// Every searcher copes with noisy scores: on the 5-D sphere (values span
/// about 0..250 on the box) with score noise of standard deviation 2, the
/// true value of the candidate it reports as best beats the best of
/// uniform random search with the same budget.
/// Budgets: evo 1000, CMA-ES 1000, BO 60, RL 600 evaluations, in batches of 10.
#[test]
fn every_searcher_copes_with_noisy_scores() {
    let f = TestFunction::Sphere { dim: 5 };
    let noise = Normal::new(0.0, 2.0).unwrap();
    for (kind, budget) in [
        (SearcherKind::EVO, 1000),
        (SearcherKind::CMAES, 1000),
        (SearcherKind::BO, 60),
        (SearcherKind::RL, 600),
    ] {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let random_best = (0..budget)
            .map(|_| f.value(&(0..5).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
            .fold(f64::INFINITY, f64::min);
        let mut s = searcher(kind, 5, 11);
        let mut used = 0;
        while used < budget {
            let xs = s.ask(10).unwrap();
            assert_in_box(&xs, 5, kind.as_str());
            let scores: Vec<f64> = xs
                .iter()
                .map(|x| f.score(x) + noise.sample(&mut rng))
                .collect();
            s.tell(&xs, &scores).unwrap();
            used += 10;
        }
        let (bx, bs) = s.best().unwrap();
        assert_in_box(std::slice::from_ref(&bx), 5, kind.as_str());
        assert!(bs.is_finite());
        let true_best = f.value(&bx);
        assert!(
            true_best < random_best,
            "{kind}: true value of the reported best {true_best} (reported {bs}) vs random search's best {random_best} in {budget} evaluations"
        );
    }
}

/// NaN and infinite scores, length mismatches, wrong dimensions and points
/// outside the box are clear errors, and leave the searcher unchanged.
#[test]
fn bad_tells_are_clear_errors_and_change_nothing() {
    for kind in SearcherKind::all() {
        let mut s = searcher(kind, 3, 8);
        // Some history first, so that state is not trivial.
        for _ in 0..5 {
            let xs = s.ask(10).unwrap();
            let scores: Vec<f64> = xs.iter().map(|x| x[0] - x[1]).collect();
            s.tell(&xs, &scores).unwrap();
        }
        let before = serde_json::to_string(&s.state().unwrap()).unwrap();
        let xs = s.ask(4).unwrap();
        let after_ask = serde_json::to_string(&s.state().unwrap()).unwrap();

        let err = s.tell(&xs, &[1.0, 2.0, f64::NAN, 3.0]).unwrap_err();
        assert!(
            matches!(err, SearchError::NonFiniteScore { index: 2, .. }),
            "{kind}: {err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("score 2") && msg.contains("NaN"),
            "{kind}: {msg}"
        );

        let err = s.tell(&xs, &[1.0, f64::INFINITY, 2.0, 3.0]).unwrap_err();
        assert!(err.to_string().contains("score 1 is inf"), "{kind}: {err}");

        let err = s.tell(&xs, &[1.0, 2.0]).unwrap_err();
        assert!(
            matches!(
                err,
                SearchError::LengthMismatch {
                    candidates: 4,
                    scores: 2
                }
            ),
            "{kind}: {err:?}"
        );

        let err = s.tell(&[vec![0.5, 0.5]], &[1.0]).unwrap_err();
        assert!(
            matches!(
                err,
                SearchError::DimensionMismatch {
                    index: 0,
                    expected: 3,
                    got: 2
                }
            ),
            "{kind}: {err:?}"
        );

        let err = s.tell(&[vec![0.5, 1.5, 0.5]], &[1.0]).unwrap_err();
        assert!(
            matches!(
                err,
                SearchError::OutOfBox {
                    index: 0,
                    coordinate: 1,
                    ..
                }
            ),
            "{kind}: {err:?}"
        );

        let now = serde_json::to_string(&s.state().unwrap()).unwrap();
        assert_eq!(now, after_ask, "{kind}: a failed tell changed the state");
        assert_ne!(before, String::new());
    }
}

/// Every searcher resumes exactly from its serialised (JSON) state: the
/// restored one asks bit for bit what the uninterrupted one asks. The
/// snapshot is taken between an ask and its tell, mid-generation. BO is
/// checked with the paper's fixed length scale and with a fitted one.
#[test]
fn every_searcher_resumes_exactly_from_serialised_state() {
    let f = TestFunction::Sphere { dim: 4 };
    let runs = SearcherKind::all()
        .map(|kind| (kind, SearcherConfig::default()))
        .chain([(SearcherKind::BO, bo_config_fitted())]);
    for (kind, config) in runs {
        let mut a = make_searcher(kind, 4, 21, &config).unwrap();
        let score = |xs: &[Vec<f64>]| xs.iter().map(|x| f.score(x)).collect::<Vec<_>>();
        // 7 rounds of 7: not a multiple of the population sizes (50, 45; λ = 8),
        // past BO's initial design and the RL warm-up.
        for _ in 0..7 {
            let xs = a.ask(7).unwrap();
            a.tell(&xs, &score(&xs)).unwrap();
        }
        let pending = a.ask(5).unwrap();
        let json = serde_json::to_string(&a.state().unwrap()).unwrap();
        let state: SearcherState = serde_json::from_str(&json).unwrap();
        assert_eq!(state.kind(), kind);
        let mut b = state.restore().unwrap();
        assert_eq!(b.name(), a.name());
        a.tell(&pending, &score(&pending)).unwrap();
        b.tell(&pending, &score(&pending)).unwrap();
        for round in 0..6 {
            let n = [3, 9, 1, 12, 5, 7][round];
            let xa = a.ask(n).unwrap();
            let xb = b.ask(n).unwrap();
            let bits = |xs: &[Vec<f64>]| {
                xs.iter()
                    .map(|x| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            assert_eq!(
                bits(&xa),
                bits(&xb),
                "{kind}: round {round} differs after resume"
            );
            a.tell(&xa, &score(&xa)).unwrap();
            b.tell(&xb, &score(&xb)).unwrap();
        }
        assert_eq!(a.best(), b.best(), "{kind}");
        // The state after resuming serialises identically too.
        assert_eq!(
            serde_json::to_string(&a.state().unwrap()).unwrap(),
            serde_json::to_string(&b.state().unwrap()).unwrap(),
            "{kind}"
        );
    }
}

/// Same seed, same proposals; different seed, different proposals.
#[test]
fn searchers_are_seeded() {
    for kind in SearcherKind::all() {
        let first = |seed| searcher(kind, 3, seed).ask(4).unwrap();
        assert_eq!(first(1), first(1), "{kind}");
        assert_ne!(first(1), first(2), "{kind}");
    }
}

/// The searcher constructor by name.
#[test]
fn searchers_are_made_by_name() {
    for (name, kind) in [
        ("evo", SearcherKind::EVO),
        ("cmaes", SearcherKind::CMAES),
        ("bo", SearcherKind::BO),
        ("rl", SearcherKind::RL),
    ] {
        let parsed: SearcherKind = name.parse().unwrap();
        assert_eq!(parsed, kind);
        assert_eq!(kind.to_string(), name);
        assert_eq!(searcher(kind, 2, 0).name(), name);
    }
    let err = "ga".parse::<SearcherKind>().unwrap_err().to_string();
    assert!(
        err.contains("'ga'") && err.contains("(allowed: evo, bo, cmaes, rl)"),
        "{err}"
    );
    let err = make_searcher(SearcherKind::EVO, 0, 0, &SearcherConfig::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("dimension"), "{err}");
}

/// Configuration defaults (also when deserialised from an empty object) are the paper's values.
#[test]
fn config_defaults_are_the_paper_values() {
    let c: SearcherConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, SearcherConfig::default());
    let evo: EvolutionaryConfig = c.typed(SearcherKind::EVO).unwrap();
    let cmaes: CmaEsConfig = c.typed(SearcherKind::CMAES).unwrap();
    let bo: BayesOptConfig = c.typed(SearcherKind::BO).unwrap();
    let rl: RlConfig = c.typed(SearcherKind::RL).unwrap();
    assert_eq!(evo.population, 50);
    assert_eq!(evo.tournament_size, 3);
    assert_eq!(evo.blx_alpha, 0.3);
    assert_eq!(evo.mutation_rate, 0.1);
    assert_eq!(evo.mutation_strength, 0.1);
    assert_eq!(evo.elites(), 5);
    assert_eq!(cmaes.sigma0, 0.3);
    assert_eq!(cmaes.initial_mean, None);
    assert_eq!(bo.length_scale, 1.0);
    assert_eq!(bo.noise, 1e-5);
    assert_eq!(bo.n_initial, 10);
    assert!(!bo.fit_hyperparameters);
    assert_eq!(rl.hidden, 64);
    assert_eq!(rl.learning_rate, 1e-3);
    assert_eq!(rl.exploration_noise, 0.1);
    assert_eq!(rl.replay_size, 1000);
    assert_eq!(rl.batch_size, 32);
    let partial: SearcherConfig = serde_json::from_str(r#"{"evo": {"population": 20}}"#).unwrap();
    let partial: EvolutionaryConfig = partial.typed(SearcherKind::EVO).unwrap();
    assert_eq!(partial.population, 20);
    assert_eq!(partial.tournament_size, 3);
    // Hansen's default population for n = 10 and n = 40.
    assert_eq!(
        CmaEs::new(40, 0, CmaEsConfig::default())
            .unwrap()
            .params()
            .lambda,
        15
    );
}

/// The test functions take their stated minimum at their stated minimisers,
/// and nowhere lower on a random sample.
#[test]
fn test_functions_have_their_known_optima() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for f in [
        TestFunction::Sphere { dim: 10 },
        TestFunction::Rosenbrock { dim: 10 },
        TestFunction::Branin,
        TestFunction::Hartmann6,
    ] {
        for x in f.minimisers() {
            assert_in_box(std::slice::from_ref(&x), f.dim(), f.name());
            let v = f.value(&x);
            assert!(
                (v - f.min_value()).abs() < 1e-5,
                "{}: f(x*) = {v}",
                f.name()
            );
            assert_eq!(f.score(&x), -v);
        }
        for _ in 0..5000 {
            let x: Vec<f64> = (0..f.dim()).map(|_| rng.random::<f64>()).collect();
            assert!(f.value(&x) >= f.min_value() - 1e-9, "{}", f.name());
        }
    }
}

// ------------------------------------------------- budgets of the presets

/// In the `quick` and `medium` presets, every searcher updates its model
/// (generation steps, proposer updates, GP observations) within the run's
/// samples, asked and told as the loop does (N_r rounds of N_s per
/// iteration); with the paper's budgets in the quick preset's 24 samples the
/// evolutionary and RL searchers stayed random search (0 updates).
#[test]
fn every_searcher_updates_its_model_within_the_small_presets() {
    use robocraft_codesign::{CodesignConfig, Preset};
    let dim = 12;
    for preset in [Preset::QUICK, Preset::MEDIUM] {
        for kind in SearcherKind::all() {
            let c = CodesignConfig::preset(preset, "bez1", kind);
            let mut s = make_searcher(kind, dim, 7, &c.searchers).unwrap();
            let f = TestFunction::Sphere { dim };
            let mut per_iteration = Vec::new();
            for _ in 0..c.iterations {
                for _ in 0..c.rounds {
                    let xs = s.ask(c.samples).unwrap();
                    let scores: Vec<f64> = xs.iter().map(|x| f.score(x)).collect();
                    s.tell(&xs, &scores).unwrap();
                }
                per_iteration.push(s.progress().unwrap().count);
            }
            let p = s.progress().unwrap();
            assert!(
                p.count >= 1,
                "{kind} in the {preset:?} preset: {} {} after {} samples",
                p.count,
                p.unit,
                c.iterations * c.rounds * c.samples
            );
            // Generation-based searchers step at least once per iteration after the first.
            if [SearcherKind::EVO, SearcherKind::CMAES].contains(&kind) {
                assert!(
                    p.count >= c.iterations - 1,
                    "{kind} {preset:?}: {per_iteration:?}"
                );
            }
        }
    }
    // The paper preset keeps the paper's values.
    let paper = CodesignConfig::preset(Preset::PAPER, "bez1", SearcherKind::EVO);
    assert_eq!(paper.searchers, SearcherConfig::default());
}
