//! NumPy arrays in and out.
//!
//! Inputs are validated (dimensions, shape, dtype) and copied into contiguous Rust vectors
//! with the GIL held, whatever their memory layout (C or Fortran order, strided slices,
//! negative strides, either byte order); the work then runs on the copies with the GIL
//! released. Coordinates are processed in `float32` (float64 inputs are rounded once, as
//! `astype(np.float32)` would); the core accumulates sums in `f64`. Where precision far from
//! the origin matters — completion and point-cloud files — [`coords`] keeps float64 input as
//! float64, and the results come back as float64.
//!
//! Anything that is not an `ndarray` (a list, a tuple, ...) goes through
//! `numpy.asarray(x, dtype=float64)` first (`uint8` for colours, `bool` for masks, numpy's
//! own inference for triangle indices), so nested lists of numbers work. An `ndarray` of
//! another dtype (integers where floats are expected, float16, objects, floats as triangle
//! indices) is refused with a `ShapeError` rather than converted silently. Triangle indices
//! may be of any integer dtype, masks bool or any integer dtype; depth images are uint16
//! (raw units) or float32/float64 (metres).

use crate::error::{core_err, shape_err};
use gascn_core::{Coords, Error, Point3, Point3d};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyUntypedArray};
use pyo3::prelude::*;

/// `obj` as an ndarray: itself, or `numpy.asarray(obj, dtype=list_dtype)` (numpy's own
/// inference for `None`).
fn ndarray<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    expected: &str,
    list_dtype: Option<&str>,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        return Ok(arr.clone());
    }
    let py = obj.py();
    let converted = py
        .import("numpy")?
        .call_method1("asarray", (obj, list_dtype))
        .map_err(|e| {
            let ty = obj
                .get_type()
                .name()
                .map_or_else(|_| "?".to_owned(), |n| n.to_string());
            shape_err(
                what,
                expected,
                &format!("a `{ty}` that numpy cannot convert ({e})"),
            )
        })?;
    Ok(converted.cast_into::<PyUntypedArray>()?)
}

/// `"int64 array of shape (5, 2)"`.
fn describe(arr: &Bound<'_, PyUntypedArray>) -> String {
    let dtype = arr
        .dtype()
        .str()
        .map_or_else(|_| "?".to_owned(), |s| s.to_string());
    let shape = arr.shape();
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    format!("{dtype} array of shape {dims}")
}

/// Copies a float32/float64 array (already checked to be one) into a row-major `Vec<f32>`.
fn floats(arr: &Bound<'_, PyUntypedArray>, what: &str) -> PyResult<Vec<f32>> {
    if let Ok(a) = arr.cast::<PyArrayDyn<f32>>() {
        let ro = a
            .try_readonly()
            .map_err(|e| shape_err(what, "a readable array", &e.to_string()))?;
        // `as_slice` also accepts Fortran order, whose memory order is not row-major.
        return Ok(match ro.as_slice() {
            Ok(s) if a.is_c_contiguous() => s.to_vec(),
            // ndarray iterates in logical (row-major) order for any strides.
            _ => ro.as_array().iter().copied().collect(),
        });
    }
    if let Ok(a) = arr.cast::<PyArrayDyn<f64>>() {
        let ro = a
            .try_readonly()
            .map_err(|e| shape_err(what, "a readable array", &e.to_string()))?;
        // Rounds to nearest, as numpy's astype(float32); out-of-range values become ±inf and
        // are then reported as non-finite by the core.
        #[allow(clippy::cast_possible_truncation)]
        return Ok(ro.as_array().iter().map(|&x| x as f32).collect());
    }
    // A float32/float64 of the other byte order: let numpy swap it.
    let native = arr
        .call_method1("astype", ("=f4",))?
        .cast_into::<PyUntypedArray>()?;
    floats(&native, what)
}

fn is_float(arr: &Bound<'_, PyUntypedArray>) -> bool {
    let dt = arr.dtype();
    dt.kind() == b'f' && matches!(dt.itemsize(), 4 | 8)
}

/// A cloud argument: a float32/float64 array of shape `[N, 3]` (N may be 0; the core rejects
/// empty clouds where it must).
pub(crate) fn points(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Point3>> {
    const EXPECTED: &str = "a float32 or float64 array of shape (N, 3)";
    let arr = ndarray(obj, what, EXPECTED, Some("float64"))?;
    if !(arr.ndim() == 2 && arr.shape()[1] == 3 && is_float(&arr)) {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    }
    Ok(floats(&arr, what)?
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect())
}

/// A cloud argument at its own precision (see [`coords`]).
pub(crate) enum Cloud {
    /// From a float32 array.
    F32(Vec<Point3>),
    /// From a float64 array (or a list, which numpy makes float64).
    F64(Vec<Point3d>),
}

impl Cloud {
    /// The positions, borrowed, for the core.
    pub(crate) fn coords(&self) -> Coords<'_> {
        match self {
            Cloud::F32(p) => Coords::F32(p),
            Cloud::F64(p) => Coords::F64(p),
        }
    }
}

/// A cloud argument whose precision matters (completion, point-cloud files): a float32 array
/// stays float32, a float64 array (or a list) stays float64, so coordinates far from the
/// origin keep their digits.
pub(crate) fn coords(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Cloud> {
    const EXPECTED: &str = "a float32 or float64 array of shape (N, 3)";
    let arr = ndarray(obj, what, EXPECTED, Some("float64"))?;
    if !(arr.ndim() == 2 && arr.shape()[1] == 3 && is_float(&arr)) {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    }
    if arr.dtype().itemsize() == 4 {
        return Ok(Cloud::F32(
            floats(&arr, what)?
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect(),
        ));
    }
    let flat: Vec<f64> = elements(&arr, what, "=f8")?;
    Ok(Cloud::F64(
        flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    ))
}

/// A `[N, 3]` float64 array of `points` (a fresh, writable array).
pub(crate) fn points_out_f64<'py>(
    py: Python<'py>,
    points: Vec<Point3d>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = points.len();
    PyArray1::from_vec(py, points.into_flattened()).reshape([n, 3])
}

/// A `[N, 3]` array of a cloud's positions: float64 when it has them, else float32.
pub(crate) fn positions_out<'py>(
    py: Python<'py>,
    points: Vec<Point3>,
    exact: Option<Vec<Point3d>>,
) -> PyResult<Bound<'py, PyUntypedArray>> {
    Ok(match exact {
        Some(e) => points_out_f64(py, e)?
            .into_any()
            .cast_into::<PyUntypedArray>()?,
        None => points_out(py, points)?
            .into_any()
            .cast_into::<PyUntypedArray>()?,
    })
}

/// A per-point scalar argument: a float array of shape `[M]` or `[M, 1]`, or one number for
/// all `m` points.
pub(crate) fn per_point(obj: &Bound<'_, PyAny>, what: &str, m: usize) -> PyResult<Vec<f32>> {
    const EXPECTED: &str = "a number or a float32/float64 array of shape (M,) or (M, 1)";
    let is_array = obj.cast::<PyUntypedArray>().is_ok();
    if !is_array {
        if let Ok(x) = obj.extract::<f64>() {
            #[allow(clippy::cast_possible_truncation)]
            return Ok(vec![x as f32; m]);
        }
    }
    let arr = ndarray(obj, what, EXPECTED, Some("float64"))?;
    let ok_shape = matches!(arr.shape(), [] | [_] | [_, 1]);
    if !(ok_shape && is_float(&arr)) {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    }
    let v = floats(&arr, what)?;
    Ok(if arr.ndim() == 0 { vec![v[0]; m] } else { v })
}

/// A colour argument: a uint8 array of shape `[N, 3]`.
pub(crate) fn colors(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u8; 3]>> {
    const EXPECTED: &str = "a uint8 array of shape (N, 3)";
    let arr = ndarray(obj, what, EXPECTED, Some("uint8"))?;
    if !(arr.ndim() == 2 && arr.shape()[1] == 3) {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    }
    let Ok(a) = arr.cast::<PyArray2<u8>>() else {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    };
    let ro = a
        .try_readonly()
        .map_err(|e| shape_err(what, "a readable array", &e.to_string()))?;
    Ok(ro
        .as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect())
}

/// A `[N, 3]` float32 array of `points` (a fresh, writable array).
pub(crate) fn points_out<'py>(
    py: Python<'py>,
    points: Vec<Point3>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = points.len();
    PyArray1::from_vec(py, points.into_flattened()).reshape([n, 3])
}

/// A `[N, 3]` uint8 array of `colors`.
pub(crate) fn colors_out<'py>(
    py: Python<'py>,
    colors: Vec<[u8; 3]>,
) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let n = colors.len();
    PyArray1::from_vec(py, colors.into_flattened()).reshape([n, 3])
}

/// A `[rows, cols]` array of `v` (row-major, `v.len() == rows * cols`).
pub(crate) fn table<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    PyArray1::from_vec(py, v).reshape([rows, cols])
}

/// Indices as int64, numpy's index type.
pub(crate) fn indices_i64(v: &[u32]) -> Vec<i64> {
    v.iter().map(|&i| i64::from(i)).collect()
}

/// Marks `arr` read-only (for arrays held by frozen objects) and returns it.
pub(crate) fn read_only<'py, A>(arr: Bound<'py, A>) -> PyResult<Bound<'py, A>> {
    arr.as_any().getattr("flags")?.setattr("writeable", false)?;
    Ok(arr)
}

/// Copies an array whose dtype is `T` in native byte order (`native` names it for numpy,
/// e.g. `"=u2"`) into a row-major `Vec<T>`; another integer/bool dtype (or the other byte
/// order) is cast with `astype(native)` first, which the callers only allow where it is
/// lossless.
fn elements<T: numpy::Element + Copy>(
    arr: &Bound<'_, PyUntypedArray>,
    what: &str,
    native: &str,
) -> PyResult<Vec<T>> {
    let cast;
    let arr = if let Ok(a) = arr.cast::<PyArrayDyn<T>>() {
        a
    } else {
        cast = arr.call_method1("astype", (native,))?;
        cast.cast::<PyArrayDyn<T>>()?
    };
    let ro = arr
        .try_readonly()
        .map_err(|e| shape_err(what, "a readable array", &e.to_string()))?;
    Ok(match ro.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    })
}

/// A triangle argument: an integer array (any signed or unsigned dtype) of shape `[F, 3]`.
/// Indices must lie in `0..2³²`; the core checks them against the vertex count.
pub(crate) fn triangles(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u32; 3]>> {
    const EXPECTED: &str = "an integer array of shape (F, 3)";
    // Lists keep numpy's inference, so `[[0, 1, 2.5]]` is refused rather than truncated.
    let arr = ndarray(obj, what, EXPECTED, None)?;
    let kind = arr.dtype().kind();
    if !(arr.ndim() == 2 && arr.shape()[1] == 3 && matches!(kind, b'i' | b'u')) {
        return Err(shape_err(what, EXPECTED, &describe(&arr)));
    }
    let out_of_range = |i: usize, v: String| {
        core_err(Error::invalid(
            "triangles",
            format!("triangle {} has the index {v}, outside 0..2**32", i / 3),
        ))
    };
    let flat: Vec<u32> = if kind == b'u' {
        let v: Vec<u64> = elements(&arr, what, "=u8")?;
        v.iter()
            .enumerate()
            .map(|(i, &x)| u32::try_from(x).map_err(|_| out_of_range(i, x.to_string())))
            .collect::<PyResult<_>>()?
    } else {
        let v: Vec<i64> = elements(&arr, what, "=i8")?;
        v.iter()
            .enumerate()
            .map(|(i, &x)| u32::try_from(x).map_err(|_| out_of_range(i, x.to_string())))
            .collect::<PyResult<_>>()?
    };
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// A depth image argument, row-major.
pub(crate) enum Depth {
    /// uint16 raw sensor units.
    Raw(Vec<u16>),
    /// float32/float64 metres (as float32).
    Metres(Vec<f32>),
}

/// A depth image argument: a 2-D uint16 or float32/float64 array, with its `(height, width)`.
pub(crate) fn depth(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Depth, [usize; 2])> {
    const EXPECTED: &str = "a uint16, float32 or float64 array of shape (H, W)";
    let arr = ndarray(obj, what, EXPECTED, Some("float64"))?;
    let dt = arr.dtype();
    let raw = dt.kind() == b'u' && dt.itemsize() == 2;
    let shape = match arr.shape() {
        &[h, w] if raw || is_float(&arr) => [h, w],
        _ => return Err(shape_err(what, EXPECTED, &describe(&arr))),
    };
    let image = if raw {
        Depth::Raw(elements(&arr, what, "=u2")?)
    } else {
        Depth::Metres(floats(&arr, what)?)
    };
    Ok((image, shape))
}

/// A mask argument: a bool or integer array of exactly `shape` (nonzero = true), row-major.
pub(crate) fn mask(obj: &Bound<'_, PyAny>, what: &str, shape: [usize; 2]) -> PyResult<Vec<bool>> {
    let expected = format!(
        "a bool or integer array of shape ({}, {}) (the depth image's)",
        shape[0], shape[1]
    );
    let arr = ndarray(obj, what, &expected, Some("bool"))?;
    if !(arr.shape() == shape && matches!(arr.dtype().kind(), b'b' | b'i' | b'u')) {
        return Err(shape_err(what, &expected, &describe(&arr)));
    }
    // `astype(bool)` is `!= 0` for integers.
    elements(&arr, what, "?")
}
