//! The limits on what a user gives (issue 45): counts out of their stated
//! range, and a buffer larger than the machine's available memory, are
//! errors naming the field before anything is allocated.

use robocraft_agents::run::limits::{
    available_memory, buffer_bytes, check_buffer_memory, require_in_range,
};

#[test]
fn counts_out_of_range_name_the_field_and_the_range() {
    require_in_range(&[("num_envs", 8, 1024)]).unwrap();
    let e = require_in_range(&[("num_envs", 8, 1024), ("dataset_size", 0, 10)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("dataset_size") && e.contains("1..=10"), "{e}");
    let e = require_in_range(&[("num_envs", 100_000, 1024)])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("num_envs") && e.contains("100000") && e.contains("1..=1024"),
        "{e}"
    );
}

#[test]
fn a_buffer_beyond_the_machines_memory_is_refused_before_allocation() {
    // (2 × 27 + 5 + 2) × 4 bytes a transition at the fall-recovery widths.
    assert_eq!(buffer_bytes(1, 27, 5), Some(244));
    assert_eq!(buffer_bytes(u64::MAX, 27, 5), None);
    let e = check_buffer_memory("dataset_size", u64::MAX, 27, 5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("dataset_size") && e.contains("too large"), "{e}");
    check_buffer_memory("buffer_size", 1000, 27, 5).unwrap();
    let Some(available) = available_memory() else {
        eprintln!("note: no /proc/meminfo; the memory check is skipped here");
        return;
    };
    // Just more than the machine has (if that is within the stated maximum,
    // it is what a config could ask for).
    let too_many = available / 244 + 1;
    let e = check_buffer_memory("dataset_size", too_many, 27, 5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("dataset_size") && e.contains("GiB") && e.contains("available"),
        "{e}"
    );
}
