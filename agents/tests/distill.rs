//! Distillation learns (a small seeded DAgger run cuts the imitation loss
//! by a stated factor), resumes exactly, records the student's convention,
//! and refuses bad settings.

use std::path::Path;

use robocraft_agents::run::checkpoint_observation;
use robocraft_agents::run::{DistillConfig, distill};
use robocraft_agents::run::{load_agent, save_agent};
use robocraft_agents::{Agent, AgentConfig};
use robocraft_env::Env;
use robocraft_env::fall_recovery::{FallRecoveryEnv, ObservationConvention};

fn small(seed: u64) -> AgentConfig {
    let mut c = AgentConfig::crossq();
    c.actor_hidden = vec![64, 64];
    c.critic_hidden = vec![64, 64];
    c.batch_size = 64;
    c.threads = 1;
    c.seed = seed;
    c
}

/// An untrained agent as the teacher: a fixed, smooth function of the
/// observation, which the student must learn.
fn teacher(dir: &Path) {
    let v = 2.0 * std::f32::consts::PI;
    let agent = Agent::new(small(7), 27, vec![-v; 5], vec![v; 5]).unwrap();
    save_agent(&agent, dir).unwrap();
}

fn config(teacher: &Path, rounds: usize) -> DistillConfig {
    let mut c = DistillConfig {
        teacher: teacher.into(),
        robots: vec!["bez2".into()],
        num_envs: 2,
        rounds,
        steps_per_round: 300,
        updates_per_round: 400,
        batch_size: 64,
        beta0: 0.5,
        dataset_size: 5000,
        init_from_teacher: false,
        critic_warmup_steps: 100,
        eval_episodes: 0,
        seed: 3,
        student: AgentConfig {
            lr: 1e-3,
            ..small(1)
        },
        ..DistillConfig::default()
    };
    c.env.episode_seconds = 2.0;
    c
}

/// Mean squared error (normalised actions, summed over components) of
/// `student` (reference observations) to `teacher` (delayed ones) over the
/// states of 4 teacher-driven episodes on bez2.
fn imitation_error(teacher: &Agent, student: &Agent) -> f32 {
    use rand::SeedableRng;
    let env_config = robocraft_env::fall_recovery::FallRecoveryConfig {
        episode_seconds: 2.0,
        ..Default::default()
    };
    let mut env = FallRecoveryEnv::from_names(&["bez2"], env_config).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (mut sum, mut n) = (0.0f32, 0);
    for seed in 100..104 {
        env.reset(Some(seed), None).unwrap();
        loop {
            let t_obs = env.observation_as(ObservationConvention::Delayed).unwrap();
            let s_obs = env
                .observation_as(ObservationConvention::Reference)
                .unwrap();
            let t = teacher.act_normalized(&t_obs, 1, true, &mut rng).unwrap();
            let s = student.act_normalized(&s_obs, 1, true, &mut rng).unwrap();
            sum += t
                .iter()
                .zip(&s)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>();
            n += 1;
            let step = env.step(&teacher.scale_actions(&t)).unwrap();
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    sum / n as f32
}

fn skip() -> bool {
    if robocraft_env::robots::resolve("bez2").is_err() {
        eprintln!("skipping: bundled robot bez2 not found");
        return true;
    }
    false
}

#[test]
fn dagger_cuts_the_imitation_loss_and_resumes_exactly() {
    if skip() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path().join("teacher");
    teacher(&t);

    let whole = distill(&config(&t, 3), &tmp.path().join("whole"), false).unwrap();
    assert!(whole.last_loss < whole.first_loss, "{whole:?}");
    // Learning: on states of the teacher's own episodes, the student's
    // squared error to the teacher's actions is at most a third of the
    // untrained student's.
    let teacher_agent = load_agent(&t, None).unwrap();
    let student = load_agent(&whole.final_checkpoint, None).unwrap();
    let untrained = {
        let v = 2.0 * std::f32::consts::PI;
        Agent::new(small(1), 27, vec![-v; 5], vec![v; 5]).unwrap()
    };
    let (before, after) = (
        imitation_error(&teacher_agent, &untrained),
        imitation_error(&teacher_agent, &student),
    );
    assert!(
        after < before / 3.0,
        "squared error to the teacher {before} -> {after}"
    );
    // The student observes under the default convention and says so; the
    // teacher, an old-style checkpoint, was read as delayed.
    assert_eq!(
        checkpoint_observation(&whole.final_checkpoint).unwrap(),
        ObservationConvention::Reference
    );

    // Two rounds, stopped, then one more: the same student as three in one go.
    let split = tmp.path().join("split");
    distill(&config(&t, 2), &split, false).unwrap();
    let resumed = distill(&config(&t, 3), &split, false).unwrap();
    assert_eq!(resumed.last_loss, whole.last_loss);
    let (a, b) = (
        load_agent(&whole.final_checkpoint, None).unwrap(),
        load_agent(&resumed.final_checkpoint, None).unwrap(),
    );
    assert_eq!(a.actor().params(), b.actor().params());
    assert_eq!(a.critics()[0].params(), b.critics()[0].params());

    // Other settings on the same folder are refused.
    let mut other = config(&t, 3);
    other.steps_per_round = 400;
    let e = distill(&other, &split, false).unwrap_err().to_string();
    assert!(e.contains("other settings"), "{e}");
}

#[test]
fn bad_distillation_settings_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let mut c = config(tmp.path(), 1);
    c.beta0 = 1.5;
    assert!(c.validate().unwrap_err().to_string().contains("beta0"));
    let mut c = config(tmp.path(), 1);
    c.rounds = 0;
    assert!(c.validate().unwrap_err().to_string().contains("rounds"));
    let mut c = config(tmp.path(), 1);
    c.robot_teachers.insert("nugus".into(), tmp.path().into());
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("robot_teachers")
    );
    let e = DistillConfig::load(&{
        let p = tmp.path().join("d.toml");
        std::fs::write(&p, "roundz = 3\n").unwrap();
        p
    })
    .unwrap_err()
    .to_string();
    assert!(e.contains("roundz"), "{e}");
}
