//! `include/stance_peer.h` is what cbindgen writes from the library's source today (set
//! `STANCE_BLESS=1` to rewrite it after a change), and its payloads have the Rust layout:
//! size, alignment and every field's offset, compiled by the machine's C compiler.
#![allow(missing_docs)]

use std::path::PathBuf;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn generated() -> String {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen reads the library")
        .write(&mut out);
    String::from_utf8(out).expect("UTF-8")
}

#[test]
fn the_committed_header_is_what_cbindgen_writes() {
    let path = crate_dir().join("include/stance_peer.h");
    let now = generated();
    if std::env::var_os("STANCE_BLESS").is_some() {
        std::fs::write(&path, &now).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != now {
        let first = committed
            .lines()
            .zip(now.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(committed.lines().count().min(now.lines().count()));
        panic!(
            "{} differs from the library's source from line {} (committed {:?}, generated {:?}): run `STANCE_BLESS=1 cargo test -p stance-peer --test header` and commit the header",
            path.display(),
            first + 1,
            committed.lines().nth(first),
            now.lines().nth(first)
        );
    }
}

/// Each payload's C and Rust layout, one line per fact, from one list of fields.
macro_rules! layouts {
    ($($t:ty => $c:literal [$($f:ident),* $(,)?]);* $(;)?) => {{
        let (mut c, mut rust) = (String::new(), String::new());
        $(
            c += &format!("printf(\"{0} size %zu align %zu\\n\", sizeof({0}), _Alignof({0}));\n", $c);
            rust += &format!("{} size {} align {}\n", $c, size_of::<$t>(), align_of::<$t>());
            $(
                c += &format!("printf(\"{0}.{1} %zu\\n\", offsetof({0}, {1}));\n", $c, stringify!($f));
                rust += &format!("{}.{} {}\n", $c, stringify!($f), offset_of!($t, $f));
            )*
        )*
        (c, rust)
    }};
}

#[test]
fn the_headers_payloads_have_the_rust_layout() {
    use stance_common::wire::link::LinkState;
    use stance_common::wire::messages::{Estimate, Measurement, Torque};
    use stance_common::wire::stats::{HopWindow, Stats};
    use stance_peer::{stance_parameter_t, stance_scenario_t};
    use std::mem::{align_of, offset_of, size_of};
    let (c_lines, rust) = layouts! {
        Measurement => "stance_measurement_t" [seq, t_sample_ns, t_publish_ns, n_states, n_inputs, y, applied_torque_nm, answered_seq];
        Estimate => "stance_estimate_t" [seq, t_sample_ns, t_publish_ns, n_states, updates, x_control, x_now, compute_ns, command_seq, update_mask];
        Torque => "stance_torque_t" [seq, t_sample_ns, t_publish_ns, n_inputs, status, torque_nm, iterations, reserved, solve_ns, objective];
        Stats => "stance_stats_t" [seq, t_publish_ns, pid, role, incarnation, n_hops, samples, window_samples, window_ns, misses, miss_events, rejected, statuses, iterations_p50, iterations_max, hops];
        HopWindow => "stance_hop_window_t" [name, count, p50_ns, p99_ns, max_ns];
        LinkState => "stance_link_t" [seq, t_publish_ns, pid, peers, remote, bridged, disputed, reserved];
        stance_parameter_t => "stance_parameter_t" [name, value];
        stance_scenario_t => "stance_scenario_t" [name, model, n_states, n_inputs, linear, dt_s, duration_s, ticks, substeps, sensory_delay_ticks, motor_delay_ticks, reserved, sensory_delay_ms, motor_delay_ms, seed, initial_state, torque_limit_nm, process_torque_std_nm, measurement_std, more_noise, n_parameters, a_continuous, b_continuous, a_discrete, b_discrete, parameters];
    };
    let dir = std::env::temp_dir().join(format!("stance-peer-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("layout.c");
    std::fs::write(
        &src,
        format!(
            "#include <stdio.h>\n#include \"stance_peer.h\"\nint main(void) {{\n{c_lines}return 0;\n}}\n"
        ),
    )
    .unwrap();
    let exe = dir.join("layout");
    let cc = std::process::Command::new("cc")
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(crate_dir().join("include"))
        .arg("-o")
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("a C compiler (cc): .ci/run installs one");
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
    let out = std::process::Command::new(&exe).output().unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), rust);
    // The layouts of docs/protocol.md's tables, byte for byte.
    for (name, bytes) in [
        ("stance_measurement_t", 136),
        ("stance_estimate_t", 184),
        ("stance_torque_t", 88),
        ("stance_stats_t", 376),
        ("stance_link_t", 40),
    ] {
        assert!(
            rust.contains(&format!("{name} size {bytes} align 8\n")),
            "{name}: {rust}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
