//! Deep, long and cyclic model files; what `check` must know; unreadable input.
//!
//! Every case runs `check` and `eval` (which would write a file) against the release binary:
//! each must end in exit 1 with the place (`m.toml:LINE:COL`) and the fix, and leave nothing
//! in the output directory.

use super::{assert_refused, cand_in, listing, text, write};
use std::path::Path;

const HEADER: &str = "[surfaces]\nA = { preset = \"P\" }\nX = { preset = \"X2\" }\n[model]\n";

/// A model file of `HEADER` and `phi = "…"` (line 5).
fn model(phi: &str) -> String {
    format!("{HEADER}phi = \"{phi}\"\n")
}

/// `check` and `eval` of `text` both refuse it with every one of `needles`; nothing is left.
#[track_caller]
fn refused(text: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", text);
    for args in [
        &["check", "m.toml"][..],
        &["eval", "m.toml", "--res", "4", "-o", "out.npy", "--backend", "cpu"][..],
    ] {
        let o = cand_in(dir.path(), args);
        assert_refused(&o, needles);
        // Deep input once aborted here: the whole message is a bounded few lines.
        assert!(text_len(&o) < 4000, "{args:?}: {} bytes of message", text_len(&o));
    }
    nothing_left(dir.path());
}

fn text_len(o: &std::process::Output) -> usize {
    o.stdout.len() + o.stderr.len()
}

#[track_caller]
fn nothing_left(dir: &Path) {
    assert_eq!(listing(dir), ["m.toml"], "a file was left behind");
}

#[test]
fn deep_and_long_expressions_are_refused_at_their_place() {
    let depth = ["nests more than 256 levels", "list all their terms in one"];
    refused(
        &model(&format!("{}A{}", "(".repeat(10_000), ")".repeat(10_000))),
        &["m.toml:5:", depth[0], depth[1]],
    );
    refused(
        &model(&format!("{}A{}", "abs(".repeat(8_000), ")".repeat(8_000))),
        &["m.toml:5:", depth[0]],
    );
    refused(
        &model(&format!("{}A", "-".repeat(200_000))),
        &["m.toml:5:263", depth[0]],
    );
    // 50,000 terms (100 KB) once passed check and then aborted; 1,000,000 terms are refused
    // at the 257th `+`, the first past the limit.
    refused(
        &model(&vec!["A"; 50_000].join(" + ")),
        &["m.toml:5:1034", depth[0], depth[1]],
    );
    refused(&model(&vec!["A"; 1_000_000].join(" + ")), &["m.toml:5:1034", depth[0]]);
    let nodes = ["holds more than 65536 nodes", "use fewer or smaller pieces"];
    refused(
        &model(&format!("max({})", vec!["A"; 100_000].join(", "))),
        &["m.toml:5:", nodes[0], nodes[1]],
    );
}

#[test]
fn derived_chains_are_limited_and_cycles_show_their_path() {
    let mut chain = String::from("[surfaces]\nS0 = { preset = \"P\" }\n");
    for i in 1..5_000 {
        chain.push_str(&format!("S{i} = \"S{}\"\n", i - 1));
    }
    chain.push_str("[model]\nphi = \"S4999\"\n");
    refused(
        &chain,
        &[
            "nests more than 256 levels",
            "through derived surfaces S4999 → S4998",
            "m.toml:",
        ],
    );
    // Each level doubles the tree: 2^40 nodes if nothing stopped it.
    let mut doubling = String::from("[surfaces]\nS0 = { preset = \"P\" }\n");
    for i in 1..40 {
        doubling.push_str(&format!("S{i} = \"S{0} + S{0}\"\n", i - 1));
    }
    doubling.push_str("[model]\nphi = \"S39\"\n");
    refused(
        &doubling,
        &[
            "holds more than 65536 nodes",
            "counting each use of a derived surface",
            "m.toml:",
        ],
    );
    let cycle = "[surfaces]\nA = \"B + 1\"\nB = \"2 * A\"\n[model]\nphi = \"A\"\n";
    refused(
        cycle,
        &[
            "`A` refers to itself: A → B → A",
            "m.toml:3:10",
            "define one of them from periodic surfaces",
        ],
    );
}

#[test]
fn deep_toml_is_a_clean_error() {
    for value in [
        format!("{}1{}", "[".repeat(100_000), "]".repeat(100_000)),
        format!("{}1{}", "{ a = ".repeat(100_000), "}".repeat(100_000)),
    ] {
        let text = format!("[model]\nphi = \"1\"\nlevel = {value}\n");
        refused(
            &text,
            &["TOML syntax", "m.toml:3:", "remove the extra brackets or braces"],
        );
    }
}

#[test]
fn check_refuses_what_eval_refuses_with_a_place() {
    let fix = "convolve surfaces whose terms repeat over it";
    refused(&model("conv(x, A)"), &["m.toml:5:8", "uses the coordinates", fix]);
    refused(
        &model("A + conv(A * A, X)"),
        &[
            "m.toml:5:12",
            "the operand `X` of conv(…) does not repeat over one cell",
            fix,
        ],
    );
    refused(
        &model("A^1000000000"),
        &["m.toml:5:10", "larger than 16777216", "use a smaller exponent"],
    );
    // What only the GPU cannot run is a note, and the CPU runs it.
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "m.toml",
        model(&format!("max({})", vec!["A + 1"; 17_000].join(", "))),
    );
    let o = cand_in(dir.path(), &["check", "m.toml"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(
        text(&o).contains("note: `--backend gpu` would refuse this model"),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("a GPU kernel evaluates at most 4096"), "{}", text(&o));
}

#[test]
fn unreadable_input_is_placed_said_once_and_bounded() {
    // Not UTF-8: the line, the column and the byte.
    let mut bytes = model("A").into_bytes();
    bytes.splice(bytes.len() - 3..bytes.len() - 3, [0xFFu8]);
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", &bytes);
    let o = cand_in(dir.path(), &["check", "m.toml"]);
    assert_refused(
        &o,
        &["not UTF-8", "byte 69 is 0xFF", "m.toml:5:8", "save the file as UTF-8"],
    );
    nothing_left(dir.path());
    // An OS error is said once.
    let o = cand_in(dir.path(), &["eval", "missing.toml", "-o", "out.npy"]);
    assert_refused(&o, &["cannot read model file `missing.toml`"]);
    assert_eq!(text(&o).matches("No such file").count(), 1, "{}", text(&o));
    nothing_left(dir.path());
    // A long line is quoted as a window around the caret.
    let long = model(&format!("A * 0.{}1 + Q", "0".repeat(900_000)));
    assert!(long.len() > 900_000);
    write(dir.path(), "m.toml", &long);
    let o = cand_in(dir.path(), &["check", "m.toml"]);
    assert_refused(&o, &["unknown surface `Q`", "m.toml:5:", "…"]);
    assert!(text_len(&o) < 1000, "{} bytes of message", text_len(&o));
    // Too large, or endless: refused before it is read whole.
    let big = std::fs::File::create(dir.path().join("m.toml")).unwrap();
    big.set_len(60 << 20).unwrap();
    for file in ["m.toml", "/dev/zero"] {
        let o = cand_in(dir.path(), &["eval", file, "-o", "out.npy"]);
        assert_refused(&o, &["is larger than 16 MiB", "check that this is the model"]);
        nothing_left(dir.path());
    }
}

/// `check` and `eval` of `text` both refuse it with every one of `needles` in at most
/// `bytes` bytes of message; nothing is left.
#[track_caller]
fn refused_within(text: &str, bytes: usize, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", text);
    for args in [
        &["check", "m.toml"][..],
        &["eval", "m.toml", "--res", "4", "-o", "out.npy", "--backend", "cpu"][..],
    ] {
        let o = cand_in(dir.path(), args);
        assert_refused(&o, needles);
        assert!(text_len(&o) < bytes, "{args:?}: {} bytes of message", text_len(&o));
    }
    nothing_left(dir.path());
}

#[test]
fn many_mistakes_are_a_bounded_message() {
    // 60,000 unknown names once wrote 13.5 MB of errors.
    let many = [
        "m.toml:5:",
        "unknown surface `Q`",
        "… and 59980 more errors",
        "60000 errors in m.toml",
    ];
    refused_within(&model(&format!("max({})", vec!["Q"; 60_000].join(", "))), 20_000, &many);
    // Each error once listed all 5,000 names (68 MB for 2,000 errors).
    let mut aliases = String::from("[surfaces]\nA = { preset = \"P\" }\n");
    for i in 0..5_000 {
        aliases.push_str(&format!("E{i} = \"A\"\n"));
    }
    aliases.push_str(&format!("[model]\nphi = \"max({})\"\n", vec!["Q"; 2_000].join(", ")));
    refused_within(
        &aliases,
        20_000,
        &[
            "unknown surface `Q` (the surfaces are: A, E0, E1,",
            "and 4993 more)",
            "2000 errors in m.toml",
        ],
    );
    // Twelve derived surfaces of 60,000 unknown names each, in 2.1 MB.
    let mut derived = String::from("[surfaces]\nA = { preset = \"P\" }\n");
    for i in 0..12 {
        derived.push_str(&format!("D{i} = \"max({})\"\n", vec!["Q"; 60_000].join(", ")));
    }
    derived.push_str("[model]\nphi = \"A\"\n");
    refused_within(
        &derived,
        20_000,
        &["m.toml:3:", "unknown surface `Q`", "720000 errors in m.toml"],
    );
}

#[test]
fn copies_of_derived_surfaces_are_limited_in_all() {
    // Each alias of a 60,000-node surface once cost 2.8 MB: 400 of them took 1.1 GB.
    let mut text = format!(
        "[surfaces]\nA = {{ preset = \"P\" }}\nD = \"max({})\"\n",
        vec!["A"; 60_000].join(", ")
    );
    for i in 0..400 {
        text.push_str(&format!("E{i} = \"D\"\n"));
    }
    text.push_str("[model]\nphi = \"A\"\n");
    refused(
        &text,
        &[
            "hold more than 1048576 nodes in all here",
            "MAX_FILE_NODES",
            "m.toml:",
            "use fewer or smaller derived surfaces",
        ],
    );
}

#[test]
fn a_directory_is_said_without_the_os_error_number() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("dd.toml")).unwrap();
    let o = cand_in(dir.path(), &["check", "dd.toml"]);
    assert_refused(&o, &["cannot read model file `dd.toml`"]);
    assert!(!text(&o).contains("os error"), "{}", text(&o));
}
