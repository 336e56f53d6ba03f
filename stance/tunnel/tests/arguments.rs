//! The tunnel's binary refuses what it cannot run before it opens anything: a tunnel without
//! an endpoint and an out-of-range discovery period are errors that say what was expected.
//! (The tunnel at work, two hosts and a loop across it, is `stance/tests/integration/cross_host.rs`; this
//! file also makes `cargo test --workspace` build the binary that `stance tunnel` runs.)

use std::process::Command;

fn tunnel(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stance-tunnel"))
        .args(args)
        .output()
        .expect("start stance-tunnel")
}

#[test]
fn a_tunnel_without_an_endpoint_says_how_to_give_one() {
    let out = tunnel(&["--instance", "args-test"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--listen tcp/0.0.0.0:7447") && err.contains("--connect"),
        "{err}"
    );
}

#[test]
fn a_discovery_period_out_of_range_is_named_with_its_range() {
    for bad in ["0", "10001"] {
        let out = tunnel(&[
            "--instance",
            "args-test",
            "--listen",
            "tcp/127.0.0.1:0",
            "--discovery-ms",
            bad,
        ]);
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("--discovery-ms {bad}: expected 1 to 10000 ms")),
            "{err}"
        );
    }
}

#[test]
fn an_unknown_channel_to_carry_is_refused_by_name() {
    let out = tunnel(&[
        "--instance",
        "x",
        "--listen",
        "tcp/127.0.0.1:0",
        "--carry",
        "torque,pressure",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("pressure") && err.contains("measurement"),
        "{err}"
    );
}
