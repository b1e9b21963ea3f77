//! The elements: symbols and standard atomic masses (IUPAC 2021 abridged values; the mass
//! number of the longest-lived isotope in brackets for elements without a stable one).
//!
//! The one table of elements: model files check species against it, writers take masses and
//! the renderer colours and radii by atomic number from it. It lives in the model layer, which
//! imports nothing from the layers that use it (`atoms`, `render`), so none of them forms a
//! cycle; [`crate::atoms::elements`] re-exports it.

/// (symbol, standard atomic mass in g/mol), index = atomic number − 1.
const TABLE: &[(&str, f64)] = &[
    ("H", 1.008),
    ("He", 4.0026),
    ("Li", 6.94),
    ("Be", 9.0122),
    ("B", 10.81),
    ("C", 12.011),
    ("N", 14.007),
    ("O", 15.999),
    ("F", 18.998),
    ("Ne", 20.180),
    ("Na", 22.990),
    ("Mg", 24.305),
    ("Al", 26.982),
    ("Si", 28.085),
    ("P", 30.974),
    ("S", 32.06),
    ("Cl", 35.45),
    ("Ar", 39.95),
    ("K", 39.098),
    ("Ca", 40.078),
    ("Sc", 44.956),
    ("Ti", 47.867),
    ("V", 50.942),
    ("Cr", 51.996),
    ("Mn", 54.938),
    ("Fe", 55.845),
    ("Co", 58.933),
    ("Ni", 58.693),
    ("Cu", 63.546),
    ("Zn", 65.38),
    ("Ga", 69.723),
    ("Ge", 72.630),
    ("As", 74.922),
    ("Se", 78.971),
    ("Br", 79.904),
    ("Kr", 83.798),
    ("Rb", 85.468),
    ("Sr", 87.62),
    ("Y", 88.906),
    ("Zr", 91.224),
    ("Nb", 92.906),
    ("Mo", 95.95),
    ("Tc", 97.0),
    ("Ru", 101.07),
    ("Rh", 102.91),
    ("Pd", 106.42),
    ("Ag", 107.87),
    ("Cd", 112.41),
    ("In", 114.82),
    ("Sn", 118.71),
    ("Sb", 121.76),
    ("Te", 127.60),
    ("I", 126.90),
    ("Xe", 131.29),
    ("Cs", 132.91),
    ("Ba", 137.33),
    ("La", 138.91),
    ("Ce", 140.12),
    ("Pr", 140.91),
    ("Nd", 144.24),
    ("Pm", 145.0),
    ("Sm", 150.36),
    ("Eu", 151.96),
    ("Gd", 157.25),
    ("Tb", 158.93),
    ("Dy", 162.50),
    ("Ho", 164.93),
    ("Er", 167.26),
    ("Tm", 168.93),
    ("Yb", 173.05),
    ("Lu", 174.97),
    ("Hf", 178.49),
    ("Ta", 180.95),
    ("W", 183.84),
    ("Re", 186.21),
    ("Os", 190.23),
    ("Ir", 192.22),
    ("Pt", 195.08),
    ("Au", 196.97),
    ("Hg", 200.59),
    ("Tl", 204.38),
    ("Pb", 207.2),
    ("Bi", 208.98),
    ("Po", 209.0),
    ("At", 210.0),
    ("Rn", 222.0),
    ("Fr", 223.0),
    ("Ra", 226.0),
    ("Ac", 227.0),
    ("Th", 232.04),
    ("Pa", 231.04),
    ("U", 238.03),
    ("Np", 237.0),
    ("Pu", 244.0),
    ("Am", 243.0),
    ("Cm", 247.0),
    ("Bk", 247.0),
    ("Cf", 251.0),
    ("Es", 252.0),
    ("Fm", 257.0),
    ("Md", 258.0),
    ("No", 259.0),
    ("Lr", 262.0),
    ("Rf", 267.0),
    ("Db", 270.0),
    ("Sg", 269.0),
    ("Bh", 270.0),
    ("Hs", 270.0),
    ("Mt", 278.0),
    ("Ds", 281.0),
    ("Rg", 281.0),
    ("Cn", 285.0),
    ("Nh", 286.0),
    ("Fl", 289.0),
    ("Mc", 289.0),
    ("Lv", 293.0),
    ("Ts", 293.0),
    ("Og", 294.0),
];

/// The elements' symbols, H to Og, by atomic number − 1.
pub const SYMBOLS: [&str; 118] = {
    let mut s = [""; 118];
    let mut i = 0;
    while i < 118 {
        s[i] = TABLE[i].0;
        i += 1;
    }
    s
};

/// Whether `s` is an element symbol (case-sensitive, as in "Si").
pub fn is_element(s: &str) -> bool {
    SYMBOLS.contains(&s)
}

/// The atomic number of an element symbol (case-sensitive, as in "Si").
pub fn atomic_number(symbol: &str) -> Option<u32> {
    TABLE.iter().position(|(s, _)| *s == symbol).map(|i| i as u32 + 1)
}

/// The standard atomic mass of an element, in g/mol (LAMMPS `real`/`metal` mass units).
pub fn mass(symbol: &str) -> Option<f64> {
    TABLE.iter().find(|(s, _)| *s == symbol).map(|(_, m)| *m)
}

/// The symbol of atomic number `z`.
pub fn symbol(z: u32) -> Option<&'static str> {
    TABLE.get((z as usize).checked_sub(1)?).map(|(s, _)| *s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_complete_and_ordered() {
        assert_eq!(TABLE.len(), 118);
        assert_eq!(atomic_number("Si"), Some(14));
        assert_eq!(symbol(26), Some("Fe"));
        assert_eq!(atomic_number("Og"), Some(118));
        assert!((mass("Cs").unwrap() - 132.91).abs() < 1e-9);
        assert!(!is_element("si") && !is_element("Xx") && !is_element(""));
        for (z, (s, _)) in TABLE.iter().enumerate() {
            assert!(is_element(s), "{s}");
            assert_eq!(SYMBOLS[z], *s);
            assert_eq!(atomic_number(s), Some(z as u32 + 1));
        }
    }
}
