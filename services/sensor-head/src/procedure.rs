//! Pointing procedures on any [`Pointing`] head: averaged ranges, and finding where the
//! beam leaves a surface by the step in the range readings (a panel's edge, a pipe's end).

use crate::head::{HeadError, Pointing};

/// Most probes one edge search takes (a bracket of 10° halves to a PTU step in ~10).
const MAX_PROBES: usize = 24;

/// The mean of `n` fresh ranges; `None` (no return) if most of them had none.
pub fn mean_range(head: &mut impl Pointing, n: usize) -> Result<Option<f64>, HeadError> {
    let mut sum = 0.0;
    let mut got = 0usize;
    for _ in 0..n.max(1) {
        if let Some(r) = head.range()? {
            sum += r;
            got += 1;
        }
    }
    Ok((2 * got > n.max(1)).then(|| sum / got as f64))
}

/// Why [`find_edge`] found no crossing. Ranges in m (`None`: no return).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EdgeError {
    #[error(transparent)]
    Head(#[from] HeadError),
    /// The inside end reads something other than the near surface.
    #[error("the inside end does not read the near surface ({0:?} m)")]
    InsideOff(Option<f64>),
    /// Both ends read the near surface.
    #[error("the reading does not step between the ends ({inside:?} m, {outside:?} m)")]
    NoStep {
        inside: Option<f64>,
        outside: Option<f64>,
    },
}

/// Where the beam crosses an edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Commanded angles at the crossing: halfway between the last pointing on the near
    /// surface and the first beyond it (they are one PTU step apart), rad.
    pub pan: f64,
    pub tilt: f64,
    /// Where along the path from `inside` (0) to `outside` (1) it lies.
    pub s: f64,
    /// Mean ranges at the two ends (inside, outside).
    pub ends: (Option<f64>, Option<f64>),
    /// Pointings taken, the ends included.
    pub probes: usize,
}

/// Finds where, on the straight pan/tilt path from `inside` (the spot on the near surface)
/// to `outside` (the spot beyond the edge), the reading steps from the near surface to
/// what is behind it: bisection to one PTU step.
///
/// `on(s, reading, ends)` says whether a reading at `s` is (mostly) on the near surface,
/// given the mean ranges measured at both ends. A spot on the edge mixes both surfaces, so
/// "mostly" means nearer than halfway between them: the crossing is where half the spot is
/// over the edge, i.e. its centre is on it.
pub fn find_edge(
    head: &mut impl Pointing,
    inside: (f64, f64),
    outside: (f64, f64),
    on: impl Fn(f64, Option<f64>, (Option<f64>, Option<f64>)) -> bool,
) -> Result<Crossing, EdgeError> {
    let lerp = |s: f64| {
        (
            inside.0 + s * (outside.0 - inside.0),
            inside.1 + s * (outside.1 - inside.1),
        )
    };
    let mut lo = (0.0, head.point(inside.0, inside.1)?);
    let r_in = mean_range(head, 3)?;
    let mut hi = (1.0, head.point(outside.0, outside.1)?);
    let r_out = mean_range(head, 3)?;
    let ends = (r_in, r_out);
    if !on(0.0, r_in, ends) {
        return Err(EdgeError::InsideOff(r_in));
    }
    if on(1.0, r_out, ends) {
        return Err(EdgeError::NoStep {
            inside: r_in,
            outside: r_out,
        });
    }
    let mut probes = 2;
    while probes < MAX_PROBES {
        let s = (lo.0 + hi.0) / 2.0;
        let (pan, tilt) = lerp(s);
        let q = head.point(pan, tilt)?;
        probes += 1;
        // The unit cannot stop between the two: they are one step apart.
        if q == lo.1 || q == hi.1 {
            break;
        }
        if on(s, head.range()?, ends) {
            lo = (s, q);
        } else {
            hi = (s, q);
        }
    }
    Ok(Crossing {
        pan: (lo.1 .0 + hi.1 .0) / 2.0,
        tilt: (lo.1 .1 + hi.1 .1) / 2.0,
        s: (lo.0 + hi.0) / 2.0,
        ends,
        probes,
    })
}
