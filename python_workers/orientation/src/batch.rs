//! The batch API over flat row-major buffers: every operation validated (lengths, finiteness,
//! parameters) once, then applied item by item. This is what the Python bindings call; a buffer
//! of n items of size d has length n·d and the caller provides an output buffer of the right size.

use crate::action::{self, ActionRepresentation};
use crate::error::{check_angles, check_finite, Error};
use crate::project;
use crate::quat::Quat;
use crate::repr::{self, Encoding, Representation};
use crate::so3;

/// Number of items of size `d` in a buffer of length `len`.
fn items(what: &'static str, len: usize, d: usize) -> Result<usize, Error> {
    if !len.is_multiple_of(d) {
        return Err(Error::BadLength { what, item: d, len });
    }
    Ok(len / d)
}

/// Validates an input buffer and its output buffer; returns the number of items.
fn check_io(
    what: &'static str,
    input: &[f64],
    d_in: usize,
    out: &[f64],
    d_out: usize,
) -> Result<usize, Error> {
    let n = items(what, input.len(), d_in)?;
    if out.len() != n * d_out {
        return Err(Error::BadLength {
            what: "output buffer",
            item: d_out,
            len: out.len(),
        });
    }
    check_finite(what, input)?;
    Ok(n)
}

fn check_same(n1: usize, n2: usize) -> Result<(), Error> {
    if n1 != n2 {
        return Err(Error::BatchMismatch {
            first: n1,
            second: n2,
        });
    }
    Ok(())
}

#[inline]
fn q4(x: &[f64]) -> Quat {
    [x[0], x[1], x[2], x[3]]
}

/// Items of `repr` → unit quaternions (n·4).
pub fn to_quat(
    repr: Representation,
    enc: Encoding,
    x: &[f64],
    out: &mut [f64],
) -> Result<(), Error> {
    let d = repr.size();
    check_io("input", x, d, out, 4)?;
    if repr.is_angles() {
        check_angles("input", x)?;
    }
    for (xi, oi) in x.chunks_exact(d).zip(out.chunks_exact_mut(4)) {
        oi.copy_from_slice(&repr::to_quat(repr, enc, xi));
    }
    Ok(())
}

/// Quaternions (n·4) → items of `repr`.
pub fn from_quat(
    repr: Representation,
    enc: Encoding,
    q: &[f64],
    out: &mut [f64],
) -> Result<(), Error> {
    let d = repr.size();
    check_io("quaternion input", q, 4, out, d)?;
    for (qi, oi) in q.chunks_exact(4).zip(out.chunks_exact_mut(d)) {
        repr::from_quat(repr, enc, &q4(qi), oi);
    }
    Ok(())
}

/// Items of `src` → items of `dst`, through the quaternion; `enc` applies to both sides.
pub fn convert(
    src: Representation,
    dst: Representation,
    enc: Encoding,
    x: &[f64],
    out: &mut [f64],
) -> Result<(), Error> {
    let (ds, dd) = (src.size(), dst.size());
    check_io("input", x, ds, out, dd)?;
    if src.is_angles() {
        check_angles("input", x)?;
    }
    for (xi, oi) in x.chunks_exact(ds).zip(out.chunks_exact_mut(dd)) {
        repr::from_quat(dst, enc, &repr::to_quat(src, enc, xi), oi);
    }
    Ok(())
}

/// Exp of rotation vectors (n·3) → quaternions (n·4), w ≥ 0 for ‖τ‖ ≤ π (w = cos(‖τ‖/2) beyond).
pub fn exp(tau: &[f64], out: &mut [f64]) -> Result<(), Error> {
    check_io("tangent input", tau, 3, out, 4)?;
    check_angles("tangent input", tau)?;
    for (t, o) in tau.chunks_exact(3).zip(out.chunks_exact_mut(4)) {
        o.copy_from_slice(&so3::exp(&[t[0], t[1], t[2]]));
    }
    Ok(())
}

/// Log of quaternions (n·4) → rotation vectors (n·3), norm ≤ π.
pub fn log(q: &[f64], out: &mut [f64]) -> Result<(), Error> {
    check_io("quaternion input", q, 4, out, 3)?;
    for (qi, o) in q.chunks_exact(4).zip(out.chunks_exact_mut(3)) {
        o.copy_from_slice(&so3::log(&q4(qi)));
    }
    Ok(())
}

/// Quaternion inverse (conjugate of the normalised input).
pub fn inverse(q: &[f64], out: &mut [f64]) -> Result<(), Error> {
    check_io("quaternion input", q, 4, out, 4)?;
    for (qi, o) in q.chunks_exact(4).zip(out.chunks_exact_mut(4)) {
        o.copy_from_slice(&so3::inverse(&q4(qi)));
    }
    Ok(())
}

/// Item-wise a·b.
pub fn compose(a: &[f64], b: &[f64], out: &mut [f64]) -> Result<(), Error> {
    let n = check_io("first quaternion input", a, 4, out, 4)?;
    check_same(n, items("second quaternion input", b.len(), 4)?)?;
    check_finite("second quaternion input", b)?;
    for ((ai, bi), o) in a
        .chunks_exact(4)
        .zip(b.chunks_exact(4))
        .zip(out.chunks_exact_mut(4))
    {
        o.copy_from_slice(&so3::compose(&q4(ai), &q4(bi)));
    }
    Ok(())
}

/// Item-wise q·Exp(τ).
pub fn oplus(q: &[f64], tau: &[f64], out: &mut [f64]) -> Result<(), Error> {
    let n = check_io("quaternion input", q, 4, out, 4)?;
    check_same(n, items("tangent input", tau.len(), 3)?)?;
    check_finite("tangent input", tau)?;
    check_angles("tangent input", tau)?;
    for ((qi, ti), o) in q
        .chunks_exact(4)
        .zip(tau.chunks_exact(3))
        .zip(out.chunks_exact_mut(4))
    {
        o.copy_from_slice(&so3::oplus(&q4(qi), &[ti[0], ti[1], ti[2]]));
    }
    Ok(())
}

/// Item-wise Log(q1⁻¹·q2).
pub fn ominus(q1: &[f64], q2: &[f64], out: &mut [f64]) -> Result<(), Error> {
    let n = check_io("first quaternion input", q1, 4, out, 3)?;
    check_same(n, items("second quaternion input", q2.len(), 4)?)?;
    check_finite("second quaternion input", q2)?;
    for ((a, b), o) in q1
        .chunks_exact(4)
        .zip(q2.chunks_exact(4))
        .zip(out.chunks_exact_mut(3))
    {
        o.copy_from_slice(&so3::ominus(&q4(a), &q4(b)));
    }
    Ok(())
}

/// Item-wise geodesic distance in [0, π].
pub fn distance(q1: &[f64], q2: &[f64], out: &mut [f64]) -> Result<(), Error> {
    let n = check_io("first quaternion input", q1, 4, out, 1)?;
    check_same(n, items("second quaternion input", q2.len(), 4)?)?;
    check_finite("second quaternion input", q2)?;
    for ((a, b), o) in q1
        .chunks_exact(4)
        .zip(q2.chunks_exact(4))
        .zip(out.iter_mut())
    {
        *o = so3::distance(&q4(a), &q4(b));
    }
    Ok(())
}

/// Raw items of `repr` → projected items of `repr`.
pub fn project(repr: Representation, raw: &[f64], out: &mut [f64]) -> Result<(), Error> {
    let d = repr.size();
    check_io("raw input", raw, d, out, d)?;
    if repr.is_angles() {
        check_angles("raw input", raw)?;
    }
    for (xi, oi) in raw.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
        project::project(repr, xi, oi);
    }
    Ok(())
}

/// Item-wise dynamics step: states (n·4) and raw actions (n·repr.size()) → new states (n·4), in the
/// study's dynamics (`rel`, continuous sign).
pub fn apply_action(
    q: &[f64],
    repr: ActionRepresentation,
    a: &[f64],
    max_angle: f64,
    tangent_scale: f64,
    out: &mut [f64],
) -> Result<(), Error> {
    step(q, repr, a, &action::Dynamics::study(max_angle, tangent_scale), out)
}

/// Item-wise dynamics step in any [`action::Dynamics`] (action mode, quaternion sign).
pub fn step(
    q: &[f64],
    repr: ActionRepresentation,
    a: &[f64],
    dynamics: &action::Dynamics,
    out: &mut [f64],
) -> Result<(), Error> {
    dynamics.check()?;
    let d = repr.size();
    let n = check_io("state quaternion input", q, 4, out, 4)?;
    check_same(n, items("action input", a.len(), d)?)?;
    check_finite("action input", a)?;
    if repr.is_angles() {
        check_angles("action input", a)?;
    }
    for ((qi, ai), o) in q
        .chunks_exact(4)
        .zip(a.chunks_exact(d))
        .zip(out.chunks_exact_mut(4))
    {
        o.copy_from_slice(&dynamics.step(&q4(qi), repr, ai));
    }
    Ok(())
}
