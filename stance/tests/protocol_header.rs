//! `docs/stance_protocol.h` has the Rust payloads' layout: size, alignment and every field
//! offset, compiled by the machine's C compiler and compared with `offset_of!`.
#![allow(missing_docs)]

use stance_common::wire::messages::{Estimate, Measurement, Torque};
use std::mem::{align_of, offset_of, size_of};
use std::process::Command;

#[test]
fn the_c_header_matches_the_rust_layout() {
    let header = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/stance_protocol.h");
    let dir = std::env::temp_dir().join(format!("stance-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fields: [(&str, &[&str]); 3] = [
        (
            "stance_measurement_t",
            &[
                "seq",
                "t_sample_ns",
                "t_publish_ns",
                "n_states",
                "n_inputs",
                "y",
                "applied_torque_nm",
                "answered_seq",
            ],
        ),
        (
            "stance_estimate_t",
            &[
                "seq",
                "t_sample_ns",
                "t_publish_ns",
                "n_states",
                "updates",
                "x_control",
                "x_now",
                "compute_ns",
                "command_seq",
                "update_mask",
            ],
        ),
        (
            "stance_torque_t",
            &[
                "seq",
                "t_sample_ns",
                "t_publish_ns",
                "n_inputs",
                "status",
                "torque_nm",
                "iterations",
                "reserved",
                "solve_ns",
                "objective",
            ],
        ),
    ];
    let mut c = format!(
        "#include <stdio.h>\n#include \"{}\"\nint main(void) {{\n",
        header.display()
    );
    for (t, fs) in &fields {
        c += &format!("printf(\"{t} size %zu align %zu\\n\", sizeof({t}), _Alignof({t}));\n");
        for f in *fs {
            c += &format!("printf(\"{t}.{f} %zu\\n\", offsetof({t}, {f}));\n");
        }
    }
    c += "return 0;\n}\n";
    let src = dir.join("layout.c");
    std::fs::write(&src, c).unwrap();
    let exe = dir.join("layout");
    let cc = Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("a C compiler (cc)");
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
    let out = String::from_utf8(Command::new(&exe).output().unwrap().stdout).unwrap();

    let mut rust = String::new();
    macro_rules! layout {
        ($t:ty, $name:literal, [$($f:ident),*]) => {
            rust += &format!("{} size {} align {}\n", $name, size_of::<$t>(), align_of::<$t>());
            $( rust += &format!("{}.{} {}\n", $name, stringify!($f), offset_of!($t, $f)); )*
        };
    }
    layout!(
        Measurement,
        "stance_measurement_t",
        [
            seq,
            t_sample_ns,
            t_publish_ns,
            n_states,
            n_inputs,
            y,
            applied_torque_nm,
            answered_seq
        ]
    );
    layout!(
        Estimate,
        "stance_estimate_t",
        [
            seq,
            t_sample_ns,
            t_publish_ns,
            n_states,
            updates,
            x_control,
            x_now,
            compute_ns,
            command_seq,
            update_mask
        ]
    );
    layout!(
        Torque,
        "stance_torque_t",
        [
            seq,
            t_sample_ns,
            t_publish_ns,
            n_inputs,
            status,
            torque_nm,
            iterations,
            reserved,
            solve_ns,
            objective
        ]
    );
    assert_eq!(out, rust);
    std::fs::remove_dir_all(&dir).ok();
}
