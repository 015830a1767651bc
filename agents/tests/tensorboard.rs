//! The TensorBoard event writer: CRC-32C against its published check
//! value, and scalars written then read back (framing, CRCs, tags, steps,
//! values), including a damaged file.

use robocraft_agents::run::tensorboard::{
    EventWriter, ScalarSink, crc32c, read_dir_scalars, read_scalars,
};

#[test]
fn crc32c_check_value() {
    // The standard check value of CRC-32C (Castagnoli).
    assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    assert_eq!(crc32c(b""), 0);
}

#[test]
fn scalars_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = {
        let mut w = EventWriter::create(dir.path()).unwrap();
        for step in 0..50u64 {
            w.add_scalar("train/critic_loss", step * 10, 1.0 / (step as f32 + 1.0))
                .unwrap();
            w.scalar("rollout/ep_return", step * 10 + 5, -(step as f64) * 2.5);
        }
        w.flush();
        w.path().to_path_buf()
    };
    let back = read_scalars(&path).unwrap();
    assert_eq!(back.len(), 100);
    let loss: Vec<_> = back
        .iter()
        .filter(|r| r.tag == "train/critic_loss")
        .collect();
    assert_eq!(loss.len(), 50);
    for (i, r) in loss.iter().enumerate() {
        assert_eq!(r.step, i as u64 * 10);
        assert_eq!(r.value, 1.0 / (i as f32 + 1.0));
        assert!(r.wall_time > 1.6e9);
    }
    let ret: Vec<_> = back
        .iter()
        .filter(|r| r.tag == "rollout/ep_return")
        .collect();
    assert_eq!(ret[7].value, -17.5);
    assert_eq!(ret[7].step, 75);
    // A second writer in the same folder makes a second file; both are read.
    {
        let mut w = EventWriter::create(dir.path()).unwrap();
        w.add_scalar("x", 1, 2.0).unwrap();
    }
    assert_eq!(read_dir_scalars(dir.path()).unwrap().len(), 101);

    // A flipped byte is caught by the CRCs.
    let mut bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    bytes[n - 10] ^= 1;
    std::fs::write(&path, &bytes).unwrap();
    let e = read_scalars(&path).unwrap_err().to_string();
    assert!(e.contains("CRC"), "{e}");
}
