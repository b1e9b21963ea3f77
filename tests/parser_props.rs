//! Property tests of the model-file parser: it never panics, and printing parses back.

use cand_gpu::model::{Binary, Expr, Extremum, Model};
use proptest::prelude::*;

const HEADER: &str = "[surfaces]\nA = { preset = \"P\" }\nB = { preset = \"G\" }\nC = { preset = \"D\" }\n[model]\n";

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = Model::from_toml(&text, "fuzz.toml").map_err(|e| e.to_string());
    }

    #[test]
    fn token_soup_never_panics(tokens in proptest::collection::vec(prop_oneof![
        Just("A"), Just("B"), Just("Q"), Just("x"), Just("("), Just(")"), Just(","), Just("+"), Just("-"),
        Just("*"), Just("/"), Just("^"), Just("2"), Just("-1"), Just("0"), Just("1e308"), Just("1e999"), Just("."),
        Just("modulate"), Just("intersection"), Just("levels"), Just("="), Just("["), Just("]"), Just("union_min"),
        Just("min"), Just("abs"), Just("conv"), Just("sheet"), Just("é"), Just("\\\""), Just(" "),
    ], 0..40)) {
        let text = format!("{HEADER}phi = \"{}\"\n", tokens.concat());
        let _ = Model::from_toml(&text, "soup.toml").map_err(|e| e.to_string());
    }

    #[test]
    fn toml_soup_never_panics(tokens in proptest::collection::vec(prop_oneof![
        Just("[surfaces]"), Just("[model]"), Just("[atoms]"), Just("\n"), Just("A"), Just("="), Just("{"), Just("}"),
        Just("preset"), Just("\"P\""), Just("\"X(3)\""), Just("H"), Just("[[1,0,0]]"), Just("[1]"), Just(","),
        Just("phi"), Just("\"A\""), Just("cell"), Just("-1"), Just("nan"), Just("method"), Just("\"foci\""),
        Just("species"), Just("surfaces"), Just("[\"A\",\"A\",\"A\"]"), Just("level"), Just("shift"), Just("[0,0]"),
    ], 0..60)) {
        let text = tokens.join(" ");
        let _ = Model::from_toml(&text, "soup.toml").map_err(|e| e.to_string());
    }

    #[test]
    fn printed_expressions_parse_back(e in expr_strategy()) {
        let names: Vec<String> = ["A", "B", "C"].map(String::from).to_vec();
        let src = e.to_source(&names);
        let loaded = Model::from_toml(&format!("{HEADER}phi = \"{src}\"\n"), "rt.toml");
        // conv integrates over one cell: an operand with coordinates is refused at its place.
        if e.any(&|n| matches!(n, Expr::Conv(a, b) if a.uses_coords() || b.uses_coords())) {
            let err = loaded.err().map(|err| err.to_string()).unwrap_or_default();
            prop_assert!(err.contains("of conv(…) uses the coordinates"), "{}\n{}", src, err);
            return Ok(());
        }
        let m = loaded.map_err(|err| TestCaseError::fail(format!("{src}\n{err}")))?;
        prop_assert_eq!(m.phi, e, "{}", src);
    }
}

fn expr_strategy() -> impl Strategy<Value = Expr> {
    let number = prop_oneof![
        (-50i32..50).prop_map(|n| n as f64 / 4.0),
        any::<f64>().prop_filter("finite", |v| v.is_finite())
    ];
    let leaf = prop_oneof![
        (0usize..3).prop_map(Expr::Surface),
        (0usize..3).prop_map(Expr::Coord),
        number.clone().prop_map(Expr::Num),
    ];
    leaf.prop_recursive(4, 32, 3, move |inner| {
        let ops = prop_oneof![
            Just(Binary::Add),
            Just(Binary::Sub),
            Just(Binary::Mul),
            Just(Binary::Div),
            Just(Binary::UnionMin),
            Just(Binary::UnionMax),
            Just(Binary::DifferenceMin),
            Just(Binary::DifferenceMax),
            Just(Binary::Xor),
            Just(Binary::Sheet),
        ];
        let nonzero = (1i32..40).prop_map(|n| n as f64 / 4.0);
        prop_oneof![
            (ops, inner.clone(), inner.clone()).prop_map(|(op, a, b)| Expr::binary(op, a, b)),
            inner.clone().prop_map(|a| Expr::Neg(Box::new(a))),
            inner.clone().prop_map(|a| Expr::Abs(Box::new(a))),
            (inner.clone(), -3i32..4).prop_map(|(a, n)| Expr::Pow(Box::new(a), n)),
            proptest::collection::vec(inner.clone(), 2..4).prop_map(|xs| Expr::Extremum(Extremum::Max, xs)),
            proptest::collection::vec(inner.clone(), 2..4).prop_map(|xs| Expr::Extremum(Extremum::Min, xs)),
            proptest::collection::vec((inner.clone(), -4i32..4), 2..4).prop_map(|xs| {
                let (es, ls): (Vec<Expr>, Vec<i32>) = xs.into_iter().unzip();
                Expr::Intersection(es, ls.into_iter().map(|l| l as f64 / 2.0).collect())
            }),
            (inner.clone(), inner.clone(), nonzero).prop_map(|(a, b, m)| Expr::Modulate(Box::new(a), Box::new(b), m)),
            (inner.clone(), inner).prop_map(|(a, b)| Expr::Conv(Box::new(a), Box::new(b))),
        ]
    })
}
