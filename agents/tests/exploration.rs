//! Setting a policy's exploration noise: `Agent::set_log_std` makes every
//! log σ output the given constant and leaves the means, hence the
//! deterministic policy, exactly as they were; `Agent::set_ent_coef` sets α.

use robocraft_agents::nn::MlpCache;
use robocraft_agents::{Agent, AgentConfig, Algorithm};

#[test]
fn set_log_std_fixes_sigma_and_keeps_the_means() {
    let (o, a, rows) = (7, 3, 16);
    let mut config = AgentConfig::for_algorithm(Algorithm::CrossQ);
    config.actor_hidden = vec![16, 16];
    config.critic_hidden = vec![16, 16];
    config.threads = 1;
    let mut agent = Agent::new(config, o, vec![-1.0; a], vec![1.0; a]).unwrap();
    let obs: Vec<f32> = (0..rows * o)
        .map(|i| ((i * 37 % 23) as f32 - 11.0) / 4.0)
        .collect();
    let outputs = |agent: &Agent| {
        let mut cache = MlpCache::default();
        agent.actor().forward_eval(&obs, rows, &mut cache, 1);
        cache.output().to_vec()
    };
    let before = outputs(&agent);
    let spread = before
        .chunks(2 * a)
        .map(|r| r[a])
        .fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    assert!(
        spread.1 - spread.0 > 1e-3,
        "a fresh actor's log σ should vary with the observation: {spread:?}"
    );
    agent.set_log_std(-2.0);
    let after = outputs(&agent);
    for (b, f) in before.chunks(2 * a).zip(after.chunks(2 * a)) {
        assert_eq!(b[..a], f[..a], "the means must not move");
        assert!(f[a..].iter().all(|&s| s == -2.0), "log σ: {:?}", &f[a..]);
    }
    agent.set_ent_coef(0.01);
    assert!(
        (agent.ent_coef() - 0.01).abs() < 1e-7,
        "{}",
        agent.ent_coef()
    );
}
