//! Model files: what they accept, and the exact messages for what they reject.

use cand_gpu::model::{AtomsSpec, Expr, Model};

fn errors(text: &str) -> String {
    Model::from_toml(text, "m.toml")
        .expect_err("the model should be rejected")
        .to_string()
}

#[test]
fn the_issue_example_loads() {
    let m = Model::from_toml(
        r#"
[surfaces]
A  = { preset = "P" }
B  = { preset = "P", shift = [0.3, 0.3, 0.0] }
G  = { preset = "G" }
X1 = { A = [1,1,1,1], H = [[1,-1,-1],[1,-1,1],[1,1,-1],[1,1,1]], P = [0,0,0,0], L = [1,1,1,1] }
[model]
phi   = "modulate(union_min(A, B), G, 5)"
level = 0.0                  # optional, default 0
cell  = [10.0, 10.0, 10.0]   # optional physical cell lengths, default 1
"#,
        "m.toml",
    )
    .unwrap();
    assert_eq!(m.names, ["A", "B", "G", "X1"]);
    assert_eq!(m.cell, [10.0; 3]);
    let r = [0.1, 0.7, 0.35];
    let p = |r: [f64; 3]| r.iter().map(|x| (std::f64::consts::TAU * x).cos()).sum::<f64>();
    let g = m.surfaces[2].eval(r);
    let want = p(r).min(p([r[0] + 0.3, r[1] + 0.3, r[2]])) + g / 5.0;
    assert!((m.field().eval(&m.surfaces, r) - want).abs() < 1e-12);
}

#[test]
fn derived_entries_and_defaults() {
    let m = Model::from_toml(
        "[surfaces]\nA = { A = [2], H = [[0, 0, 1]] }\nD = \"A * 2\"\n[model]\nphi = \"D - 1\"\nlevel = 0.5\ncell = 3\n",
        "m.toml",
    )
    .unwrap();
    assert_eq!(m.cell, [3.0; 3]);
    assert!((m.field().eval(&m.surfaces, [0.0; 3]) - (2.0 * 2.0 - 1.0 - 0.5)).abs() < 1e-12);
}

#[test]
fn atoms_sections() {
    let m = Model::from_toml(
        "[surfaces]\nA = { preset = \"P\" }\nX1 = { preset = \"X1\" }\nX2 = { preset = \"X2\" }\n[model]\nphi = \"A\"\n\
         [atoms]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"X1\", \"X2\"]\nlevels = [0.1, 0, 0]\nspecies = \"Si\"\n",
        "m.toml",
    )
    .unwrap();
    assert_eq!(
        m.atoms,
        Some(AtomsSpec::Intersect {
            surfaces: [0, 1, 2],
            levels: [0.1, 0.0, 0.0],
            species: "Si".into()
        })
    );
    let e = errors("[surfaces]\nA = { preset = \"P\" }\n[model]\nphi = \"A\"\n[atoms]\nmethod = \"foci\"\nspecies = { max = \"Qq\" }\n");
    assert!(e.contains("`Qq` is not an element symbol"), "{e}");
    let e = errors("[surfaces]\nA = { preset = \"P\" }\n[model]\nphi = \"A\"\n[atoms]\nmethod = \"grow\"\n");
    assert!(e.contains("unknown [atoms] method `grow`"), "{e}");
}

#[test]
fn golden_unknown_name() {
    let text = "[surfaces]\nA = { preset = \"P\" }\nB = { preset = \"G\" }\n[model]\nphi = \"union_min(A, Q)\"\n";
    assert_eq!(
        errors(text),
        "error: unknown surface `Q` (the surfaces are: A, B)\n  --> m.toml:5:21\n  |\n5 | phi = \"union_min(A, Q)\"\n  |                     ^\n"
    );
}

#[test]
fn golden_expression_syntax() {
    let text = "[surfaces]\nA = { preset = \"P\" }\n[model]\nphi = \"A + * A\"\n";
    assert_eq!(
        errors(text),
        "error: expected a number, a surface name, a function call or `(`, found `*`\n  --> m.toml:4:12\n  |\n4 | phi = \"A + * A\"\n  |            ^\n"
    );
}

#[test]
fn golden_toml_syntax() {
    let e = errors("[surfaces]\nA = { preset = \"P\" \n[model]\n");
    assert!(e.starts_with("error: TOML syntax: "), "{e}");
    assert!(e.contains("--> m.toml:3:1"), "{e}");
}

#[test]
fn every_error_is_reported_with_its_place() {
    let text = r#"[surfaces]
A = { A = [1, 1], H = [[1, 0, 0], [0, 1]], L = [1, -2] }
B = { A = [1, 2, 3], H = [[1, 0, 0]] }
C = { preset = "Q" }
S = "S + A"
x = { preset = "P" }
N = { preset = "P", shift = [nan, 0, 0] }
[model]
phi = "modulate(A, S, 0) + Z"
cell = [1, 0, 1]
"#;
    let e = errors(text);
    for needle in [
        "each row of H must have 3 entries (x, y, z), found 2\n  --> m.toml:2:35",
        "H has 1 entries but A has 3\n  --> m.toml:3:",
        "unknown preset `Q`",
        "`S` refers to itself\n  --> m.toml:5:6",
        "surface name `x` is a reserved word",
        "each entry of shift must be a finite number",
        "the modulation index m must not be 0\n  --> m.toml:9:23",
        "unknown surface `Z` (the surfaces are: A, B, C, N, S)",
        "[model] cell lengths must be positive",
    ] {
        assert!(e.contains(&needle), "missing {needle:?} in\n{e}");
    }
    assert!(
        !e.contains("unknown surface `A`"),
        "a rejected surface is not unknown too:\n{e}"
    );
    let e2 = errors("[surfaces]\nA = { A = [1], H = [[1, 0, 0]], L = [0] }\n[model]\nphi = \"A\"\n");
    assert!(e2.contains("every period length λ in L must be positive"), "{e2}");
    assert!(
        errors("[surfaces]\nA = { preset = \"P\", colour = 1 }\n[model]\nphi = \"A\"\n")
            .contains("unknown key `colour` in surface `A`")
    );
    assert!(errors("[surfaces]\nA = { preset = \"P\" }\n").contains("no [model] section"));
    assert!(errors("[model]\nphi = 3\n").contains("[model] phi must be a string"));
}

#[test]
fn self_reference_through_a_cycle() {
    let e = errors("[surfaces]\nA = \"B + 1\"\nB = \"A * 2\"\n[model]\nphi = \"A\"\n");
    assert!(e.contains("refers to itself"), "{e}");
}

#[test]
fn printing_a_model_expression_parses_back() {
    let m = Model::from_toml(
        "[surfaces]\nA = { preset = \"P\" }\nB = { preset = \"G\" }\n[model]\n\
         phi = \"-(A - 2)^2 / abs(B) + max(A, B, -1) * intersection(A, B, levels = [0.5, -1]) - sheet(A, 0.1 * z) + xor(A, -B)\"\n",
        "m.toml",
    )
    .unwrap();
    let src = m.phi.to_source(&m.names);
    let again = Model::from_toml(
        &format!("[surfaces]\nA = {{ preset = \"P\" }}\nB = {{ preset = \"G\" }}\n[model]\nphi = \"{src}\"\n"),
        "m.toml",
    )
    .unwrap();
    assert_eq!(again.phi, m.phi, "{src}");
    assert!(matches!(m.phi, Expr::Binary(..)));
}

#[test]
fn atom_sets_from_array_tables() {
    let head = "[surfaces]\nA = { preset = \"P\" }\nX1 = { preset = \"X1\" }\nX2 = { preset = \"X2\" }\n[model]\nphi = \"A\"\n";
    let m = Model::from_toml(
        &format!(
            "{head}[[atoms]]\nmethod = \"foci\"\nspecies = {{ max = \"Cs\" }}\n\
             [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"A\", \"X1\", \"X2\"]\nspecies = \"Si\"\n"
        ),
        "m.toml",
    )
    .unwrap();
    assert_eq!(
        m.atoms,
        Some(AtomsSpec::Sets(vec![
            AtomsSpec::Foci {
                field: cand_gpu::model::FociField::Laplacian,
                max: Some("Cs".into()),
                min: None
            },
            AtomsSpec::Intersect {
                surfaces: [0, 1, 2],
                levels: [0.0; 3],
                species: "Si".into()
            }
        ]))
    );
    // Top-level keys come before the first table header.
    let e = errors(&format!("atoms = []\n{head}"));
    assert!(e.contains("`atoms` is an empty array"), "{e}");
    let e = errors(&format!("atoms = [1]\n{head}"));
    assert!(e.contains("[[atoms]] entry 1 must be a table"), "{e}");
    // A mistake in the second set is reported at its own line.
    let e = errors(&format!(
        "{head}[[atoms]]\nmethod = \"foci\"\nspecies = {{ max = \"Cs\" }}\n[[atoms]]\nmethod = \"grow\"\n"
    ));
    assert!(
        e.contains("unknown [atoms] method `grow`") && e.contains("m.toml:11:"),
        "{e}"
    );
}
