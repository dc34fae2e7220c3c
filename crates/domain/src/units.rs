//! Conversions at the file and wire boundaries. Inside the system everything is SI.

/// Millimetres (the seed's plan files) to metres.
pub const fn mm_to_m(mm: f64) -> f64 {
    mm * 1e-3
}
/// Metres to millimetres.
pub const fn m_to_mm(m: f64) -> f64 {
    m * 1e3
}
/// Degrees (plan files, PTU, operator displays) to radians.
pub fn deg_to_rad(deg: f64) -> f64 {
    deg.to_radians()
}
/// Radians to degrees.
pub fn rad_to_deg(rad: f64) -> f64 {
    rad.to_degrees()
}
/// Inches (the AccuRange 4000's calibrated output) to metres.
pub const fn inch_to_m(inch: f64) -> f64 {
    inch * 0.0254
}
/// Metres to inches.
pub const fn m_to_inch(m: f64) -> f64 {
    m / 0.0254
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn conversions_invert() {
        assert!((m_to_mm(mm_to_m(1420.8)) - 1420.8).abs() < 1e-9);
        assert!((rad_to_deg(deg_to_rad(43.0)) - 43.0).abs() < 1e-12);
        assert!((inch_to_m(76.0) - 1.9304).abs() < 1e-12);
        assert!((m_to_inch(inch_to_m(0.01)) - 0.01).abs() < 1e-12);
    }
}
