//! Zarr stores and parts: bad `--part`, `--part` on another format, a store of another job, an
//! output clashing with the model; each refused with exit 1, the fix named, nothing written.

use super::{assert_refused, cand_in, listing, write};

const GYROID: &str = "[surfaces]\nG = { preset = \"G\" }\n[model]\nphi = \"G\"\n";

#[test]
fn bad_parts_are_refused_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    for (part, needle) in [
        ("0/4", "--part 0/4: parts are numbered from 1"),
        ("5/4", "--part 5/4: there is no part 5 of 4"),
        ("1/0", "--part 1/0: a job has at least one part"),
        ("garbage", "--part garbage: give the part as I/N"),
        ("1/999", "999 parts is more than the 4 slabs of shards"),
    ] {
        let o = cand_in(
            dir.path(),
            &[
                "eval",
                "m.toml",
                "--res",
                "64,128,128",
                "--tile-mib",
                "1",
                "-o",
                "f.zarr",
                "--part",
                part,
            ],
        );
        assert_refused(&o, &[needle]);
        assert_eq!(listing(dir.path()), ["m.toml"], "{part}");
    }
    let o = cand_in(dir.path(), &["eval", "m.toml", "-o", "f.npy", "--part", "1/2"]);
    assert_refused(&o, &["`f.npy` is not one", ".zarr"]);
    let o = cand_in(dir.path(), &["eval", "m.toml", "-o", "f.raw", "--init"]);
    assert_refused(&o, &["ending in .zarr"]);
    assert_eq!(listing(dir.path()), ["m.toml"]);
}

#[test]
fn a_store_of_another_job_is_refused_naming_the_mismatch() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    let o = cand_in(
        dir.path(),
        &["eval", "m.toml", "--res", "8", "-o", "f.zarr", "--init", "-q"],
    );
    assert!(o.status.success(), "{}", super::text(&o));
    let before = std::fs::read(dir.path().join("f.zarr/zarr.json")).unwrap();
    let o = cand_in(
        dir.path(),
        &["eval", "m.toml", "--res", "9", "-o", "f.zarr", "--part", "1/1"],
    );
    assert_refused(
        &o,
        &[
            "`f.zarr` holds another field",
            "--res is [8,8,8] where this job has [9,9,9]",
            "rm -r",
        ],
    );
    write(dir.path(), "n.toml", GYROID.replace("\"G\"\n", "\"G + 0.1\"\n"));
    let o = cand_in(dir.path(), &["eval", "n.toml", "--res", "8", "-o", "f.zarr"]);
    assert_refused(&o, &["model file's text differs"]);
    assert_eq!(std::fs::read(dir.path().join("f.zarr/zarr.json")).unwrap(), before);
    assert_eq!(listing(&dir.path().join("f.zarr")), ["zarr.json"], "no shard written");
    // A file where the store should be.
    write(dir.path(), "g.zarr", "not a store");
    let o = cand_in(dir.path(), &["eval", "m.toml", "--res", "8", "-o", "g.zarr"]);
    assert_refused(&o, &["`g.zarr` is not a Zarr store", "it is a file"]);
}

#[test]
fn a_store_clashing_with_the_model_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.zarr", GYROID);
    let o = cand_in(dir.path(), &["eval", "m.zarr", "--res", "8", "-o", "m.zarr"]);
    assert_refused(&o, &["is the same file as the model file", "give -o another path"]);
    std::fs::create_dir(dir.path().join("s.zarr")).unwrap();
    write(&dir.path().join("s.zarr"), "m.toml", GYROID);
    let o = cand_in(dir.path(), &["eval", "s.zarr/m.toml", "--res", "8", "-o", "s.zarr"]);
    assert_refused(&o, &["is inside the store", "move the model file out"]);
    assert_eq!(listing(&dir.path().join("s.zarr")), ["m.toml"]);
}

#[test]
fn check_store_lists_the_missing_parts() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "m.toml", GYROID);
    let args = [
        "eval",
        "m.toml",
        "--res",
        "64,128,128",
        "--tile-mib",
        "1",
        "-o",
        "f.zarr",
        "-q",
        "--backend",
        "cpu",
    ];
    for part in ["1/4", "2/4", "4/4"] {
        let o = cand_in(dir.path(), &[&args[..], &["--part", part]].concat());
        assert!(o.status.success(), "{}", super::text(&o));
    }
    let o = cand_in(dir.path(), &["check-store", "f.zarr", "--parts", "4"]);
    assert_refused(
        &o,
        &[
            "missing c/2/0/0 (part 3/4)",
            "1 of its 4 shards are missing",
            "rerun --part 3/4",
        ],
    );
    let o = cand_in(dir.path(), &[&args[..], &["--part", "3/4"]].concat());
    assert!(o.status.success(), "{}", super::text(&o));
    let o = cand_in(dir.path(), &["check-store", "f.zarr"]);
    assert!(o.status.success(), "{}", super::text(&o));
    assert!(super::text(&o).contains("complete, 4 of 4 shards"));
    // The whole field in one run rewrites the same bytes.
    let shard = std::fs::read(dir.path().join("f.zarr/c/1/0/0")).unwrap();
    let o = cand_in(dir.path(), &args);
    assert!(o.status.success(), "{}", super::text(&o));
    assert_eq!(std::fs::read(dir.path().join("f.zarr/c/1/0/0")).unwrap(), shard);
    let o = cand_in(dir.path(), &["check-store", "m.toml"]);
    assert_refused(&o, &["is not a Zarr store", "--init"]);
}
