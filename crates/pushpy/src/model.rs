//! `Slider`, `PointPusher`, `LinePusher`: conversions around `pushcore::model`.

use crate::convert::{settings_from_kwargs, to_py, FloatArray};
use crate::error::{input_err, settings_err, PushResult};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pushcore::model::{Mode, State, MAX_NU};
use pushcore::{Model, Outline, PusherKind, PusherParams, Shape, Slider, SliderParams};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A slider (a rectangle, by default the paper's 0.09 m square, a disk, or a polygon
/// outline pushed on one of its faces) and its limit surface.
#[pyclass(name = "Slider", module = "pushpy", frozen)]
#[derive(Clone)]
pub struct PySlider {
    pub inner: Slider,
    /// A polygon's convex pieces (body frame) as it was given: a union's pieces, or the
    /// pieces of its outline; empty for the rectangle and the disk.
    pub pieces: Vec<Vec<[f64; 2]>>,
}

impl PySlider {
    /// A slider of the rectangle or the disk, or a polygon whose pieces come from its vertices.
    pub fn of(inner: Slider) -> Self {
        let pieces = inner.params().outline().map(|o| o.pieces().to_vec()).unwrap_or_default();
        Self { inner, pieces }
    }

    fn polygon_of(outline: &Outline, face: usize, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut params: SliderParams = settings_from_kwargs(kwargs)?;
        for k in ["shape", "vertices", "face", "a", "b", "radius"] {
            if kwargs.is_some_and(|d| d.contains(k).unwrap_or(false)) {
                return Err(settings_err(format!("a polygon slider sets {k:?} itself")));
            }
        }
        let poly = SliderParams::polygon(outline, face).map_err(|e| settings_err(e.to_string()))?;
        params.shape = poly.shape;
        params.vertices = poly.vertices;
        params.face = face;
        let inner = Slider::new(params).map_err(|e| settings_err(e.to_string()))?;
        Ok(Self { inner, pieces: outline.pieces().to_vec() })
    }

    fn outline_of(&self) -> PyResult<Outline> {
        self.inner.params().outline().map_err(|e| settings_err(e.to_string()))
    }
}

#[pymethods]
impl PySlider {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let params: SliderParams = settings_from_kwargs(kwargs)?;
        Ok(Self::of(Slider::new(params).map_err(|e| settings_err(e.to_string()))?))
    }

    /// A polygon slider (model §14) from its outline: `vertices`, a simple polygon
    /// counter-clockwise, or `pieces`, convex counter-clockwise polygons whose union is the
    /// outline (the T is two rectangles); `centre_of_mass` in the vertices' frame (default: the
    /// area centroid; uniform density). Pushed on `face` (the edge from vertex `face` to
    /// `face + 1` of the outline's vertices, `Slider.faces()`). Other keywords as for
    /// `Slider(...)`: `mass`, `mu_g`, `gravity`, `pressure_scale`, and `c`, an explicit
    /// limit-surface length replacing the uniform-pressure integral.
    #[staticmethod]
    #[pyo3(signature = (vertices = None, *, pieces = None, face = 0, centre_of_mass = None, **kwargs))]
    fn polygon(
        vertices: Option<Vec<[f64; 2]>>,
        pieces: Option<Vec<Vec<[f64; 2]>>>,
        face: usize,
        centre_of_mass: Option<[f64; 2]>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let outline = match (vertices, pieces) {
            (Some(v), None) => Outline::polygon(&v, centre_of_mass),
            (None, Some(p)) => Outline::union(&p, centre_of_mass),
            _ => return Err(settings_err("give exactly one of vertices and pieces")),
        }
        .map_err(|e| settings_err(e.to_string()))?;
        Self::polygon_of(&outline, face, kwargs)
    }

    /// The T of Push-T (model §14): a `4s x s` bar on an `s x 3s` stem, `s` = 0.03 m (a
    /// 0.12 m bar), uniform density, pushed on `face` (0: the bar's long edge; 3 and 5: the
    /// stem's sides). Other keywords as for `Slider.polygon`.
    #[staticmethod]
    #[pyo3(signature = (face = 0, s = 0.03, **kwargs))]
    fn tee(face: usize, s: f64, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let outline = Outline::tee(s).map_err(|e| settings_err(e.to_string()))?;
        Self::polygon_of(&outline, face, kwargs)
    }

    /// The same polygon pushed on another face.
    fn with_face(&self, face: usize) -> PyResult<Self> {
        let params = SliderParams { face, ..*self.inner.params() };
        let inner = Slider::new(params).map_err(|e| settings_err(e.to_string()))?;
        Ok(Self { inner, pieces: self.pieces.clone() })
    }

    /// A polygon's faces: one dict per boundary edge (`index`, `start`, `end`, `length`,
    /// `midpoint`, `normal` (inward), `tangent`, and `p_min`, `p_max`, the range of the
    /// contact coordinate a round pusher of `pusher_radius` reaches, `reachable`).
    #[pyo3(signature = (pusher_radius = 0.0))]
    fn faces<'py>(&self, py: Python<'py>, pusher_radius: f64) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let faces = self.outline_of()?.faces(pusher_radius, 0.0).map_err(|e| settings_err(e.to_string()))?;
        faces
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let d = PyDict::new(py);
                d.set_item("index", k)?;
                d.set_item("start", f.start.to_vec())?;
                d.set_item("end", f.end.to_vec())?;
                d.set_item("length", f.length)?;
                d.set_item("midpoint", f.midpoint.to_vec())?;
                d.set_item("normal", f.normal.to_vec())?;
                d.set_item("tangent", f.tangent.to_vec())?;
                d.set_item("p_min", f.p_min)?;
                d.set_item("p_max", f.p_max)?;
                d.set_item("reachable", f.reachable())?;
                Ok(d)
            })
            .collect()
    }

    /// A polygon's pushed face (`None` for the rectangle and the disk).
    #[getter]
    fn face(&self) -> Option<usize> {
        (self.inner.shape() == Shape::Polygon).then_some(self.inner.params().face)
    }

    /// A polygon's boundary vertices, `(n, 2)`, counter-clockwise, body frame (origin at the
    /// centre of mass); `None` for the rectangle and the disk.
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        if self.inner.shape() != Shape::Polygon {
            return Ok(None);
        }
        let pts: Vec<Vec<f64>> = self.inner.params().vertices.as_slice().iter().map(|p| p.to_vec()).collect();
        PyArray2::from_vec2(py, &pts).map(Some).map_err(|e| input_err(e.to_string()))
    }

    /// A polygon's convex pieces (body frame): the union's pieces as given, or a polygon's own
    /// (itself if convex, else triangles). Empty for the rectangle and the disk.
    #[getter]
    fn pieces(&self) -> Vec<Vec<[f64; 2]>> {
        self.pieces.clone()
    }

    /// The pusher heading relative to the slider's that lays a line pusher's bar (its frame's
    /// `y`) along the pushed face's tangent `d`: 0 on the rectangle and the disk,
    /// `atan2(d_y, d_x) - π/2` on a polygon face.
    #[getter]
    fn face_angle(&self) -> f64 {
        self.inner.face_angle()
    }

    /// Whether the slider is its own mirror image about the line through its centre along the
    /// pushed face's normal, the face mapped onto itself: model §7's symmetry holds (the
    /// square, the disk, the tee on face 0; not the tee on a stem's side).
    #[getter]
    fn mirror_symmetric(&self) -> bool {
        self.inner.mirror_symmetric()
    }

    /// The name the slider's shipped models go by: `square`, `disk`, `tee-face<k>` (the T of
    /// model §14 on face `k`), `polygon` for any other outline.
    #[getter]
    fn model_name(&self) -> String {
        self.inner.params().model_name()
    }

    /// The outline's area [m²].
    #[getter]
    fn area(&self) -> f64 {
        self.inner.params().area()
    }

    /// A body-frame point seen from the outline: `(s, gap, on_face)`, the contact coordinate on
    /// the pushed face, the distance outside the outline grown by `margin` (negative: inside),
    /// and whether the point faces the pushable boundary.
    #[pyo3(signature = (q, margin = 0.0))]
    fn locate(&self, q: [f64; 2], margin: f64) -> (f64, f64, bool) {
        let l = self.inner.locate_inflated(q, margin);
        (l.s, l.gap, l.on_face)
    }

    /// The paper's disk of experiment A (model §11): `radius` 0.045 m; other keywords as for
    /// `Slider(...)` (mass, gravity, mu_g, pressure_scale).
    #[staticmethod]
    #[pyo3(signature = (radius = 0.045, **kwargs))]
    fn disk(radius: f64, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut params: SliderParams = settings_from_kwargs(kwargs)?;
        if kwargs.is_some_and(|k| k.contains("shape").unwrap_or(false)) {
            return Err(settings_err("Slider.disk() sets the shape itself"));
        }
        params.shape = pushcore::Shape::Disk;
        params.radius = radius;
        Ok(Self::of(Slider::new(params).map_err(|e| settings_err(e.to_string()))?))
    }

    /// The paper's square (model §1), `side` 0.09 m.
    #[staticmethod]
    #[pyo3(signature = (side = 0.09, **kwargs))]
    fn square(side: f64, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut params: SliderParams = settings_from_kwargs(kwargs)?;
        params.shape = pushcore::Shape::Rectangle;
        params.a = side;
        params.b = side;
        Ok(Self::of(Slider::new(params).map_err(|e| settings_err(e.to_string()))?))
    }

    /// `"rectangle"`, `"disk"` or `"polygon"`.
    #[getter]
    fn shape(&self) -> &'static str {
        self.inner.shape().name()
    }

    /// Largest `|s|` of the contact coordinate (`b/2` in m, or the disk's 1.0 rad).
    #[getter]
    fn s_max(&self) -> f64 {
        self.inner.s_max()
    }

    /// Sampling standard deviation of the contact coordinate's error (model §7, §11).
    #[getter]
    fn contact_error_std(&self) -> f64 {
        self.inner.contact_error_std()
    }

    /// The contact frame at contact coordinate `s`: a dict of `r`, `n`, `d` (body frame).
    fn frame<'py>(&self, py: Python<'py>, s: f64) -> PyResult<Bound<'py, PyDict>> {
        let f = self.inner.frame(s);
        let d = PyDict::new(py);
        d.set_item("r", f.r.to_vec())?;
        d.set_item("n", f.n.to_vec())?;
        d.set_item("d", f.d.to_vec())?;
        Ok(d)
    }

    /// The outline as an `(n, 2)` array of body-frame points (a rectangle's 4 corners).
    #[pyo3(signature = (n = 64))]
    fn outline<'py>(&self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let pts: Vec<Vec<f64>> = self.inner.outline(n).iter().map(|p| p.to_vec()).collect();
        PyArray2::from_vec2(py, &pts).map_err(|e| input_err(e.to_string()))
    }

    #[getter]
    fn f_max(&self) -> f64 {
        self.inner.limit_surface().f_max
    }
    #[getter]
    fn m_max(&self) -> f64 {
        self.inner.limit_surface().m_max
    }
    #[getter]
    fn c(&self) -> f64 {
        self.inner.limit_surface().c()
    }
    #[getter]
    fn limit_surface<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let ls = self.inner.limit_surface();
        PyArray1::from_slice(py, &[ls.a11, ls.a11, ls.a33])
    }
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.params())
    }
    fn __repr__(&self) -> String {
        let p = self.inner.params();
        match p.shape {
            pushcore::Shape::Rectangle => format!("Slider(a={}, b={}, mass={}, mu_g={})", p.a, p.b, p.mass, p.mu_g),
            pushcore::Shape::Disk => format!("Slider.disk(radius={}, mass={}, mu_g={})", p.radius, p.mass, p.mu_g),
            pushcore::Shape::Polygon => format!(
                "Slider.polygon({} vertices, face={}, mass={}, mu_g={}, c={:.6})",
                p.vertices.as_slice().len(),
                p.face,
                p.mass,
                p.mu_g,
                self.inner.limit_surface().c()
            ),
        }
    }
}

pub fn parse_mode(mode: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Mode>> {
    let Some(m) = mode else { return Ok(None) };
    if m.is_none() {
        return Ok(None);
    }
    if let Ok(i) = m.extract::<i64>() {
        return u8::try_from(i)
            .ok()
            .and_then(Mode::from_index)
            .map(Some)
            .ok_or_else(|| input_err(format!("mode must be 0 (stick), 1 (slide left) or 2 (slide right), got {i}")));
    }
    match m.extract::<String>()?.as_str() {
        "stick" => Ok(Some(Mode::Stick)),
        "slide_left" => Ok(Some(Mode::SlideLeft)),
        "slide_right" => Ok(Some(Mode::SlideRight)),
        s => Err(input_err(format!("unknown mode {s:?}: use stick, slide_left or slide_right"))),
    }
}

pub fn build_model(kind: PusherKind, slider: Option<&PySlider>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Model> {
    let mut pusher: PusherParams = settings_from_kwargs(kwargs)?;
    if kwargs.is_some_and(|k| k.contains("kind").unwrap_or(false)) {
        return Err(settings_err("'kind' is set by the class (PointPusher or LinePusher)"));
    }
    pusher.kind = kind;
    let sp = slider.map(|s| *s.inner.params()).unwrap_or_default();
    Model::new(sp, pusher).map_err(|e| settings_err(e.to_string()))
}

/// Shared implementation of the two pusher classes.
pub struct ModelOps<'a>(pub &'a Model);

impl ModelOps<'_> {
    fn state_input(&self, x: &Bound<'_, PyAny>, u: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>, usize, bool)> {
        let (xs, kx, bx) = FloatArray::new(x, "x")?.rows("x", 4)?;
        let (us, ku, bu) = FloatArray::new(u, "u")?.rows("u", self.0.nu())?;
        if kx != ku || bx != bu {
            return Err(input_err(format!("x and u must have the same number of rows, got {kx} and {ku}")));
        }
        Ok((xs, us, kx, bx))
    }

    fn pad(&self, u: &[f64]) -> [f64; MAX_NU] {
        let mut out = [0.0; MAX_NU];
        out[..u.len()].copy_from_slice(u);
        out
    }

    /// Applies `g(x, u) -> [f64; 4 or 3]` row-wise.
    pub fn map_rows<'py, const K: usize>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        g: impl Fn(&Model, &State, &[f64]) -> [f64; K],
    ) -> PyResult<Bound<'py, PyAny>> {
        let (xs, us, k, batched) = self.state_input(x, u)?;
        let nu = self.0.nu();
        let mut out = Vec::with_capacity(k * K);
        for r in 0..k {
            let xv = State::from_column_slice(&xs[4 * r..4 * r + 4]);
            out.extend(g(self.0, &xv, &self.pad(&us[nu * r..nu * r + nu])));
        }
        let arr = PyArray1::from_vec(py, out);
        if batched {
            Ok(arr.reshape([k, K])?.into_any())
        } else {
            Ok(arr.into_any())
        }
    }

    pub fn jacobians<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let xs = FloatArray::new(x, "x")?.vector("x", 4)?;
        let us = FloatArray::new(u, "u")?.vector("u", self.0.nu())?;
        let (a, b) = self.0.jacobians(&State::from_column_slice(&xs), &self.pad(&us));
        let nu = self.0.nu();
        let av: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| a[(i, j)]).collect()).collect();
        let bv: Vec<Vec<f64>> = (0..4).map(|i| (0..nu).map(|j| b[(i, j)]).collect()).collect();
        Ok((PyArray2::from_vec2(py, &av).expect("rectangular"), PyArray2::from_vec2(py, &bv).expect("rectangular")))
    }
}

macro_rules! pusher_class {
    ($rust:ident, $py:literal, $kind:expr, $doc:literal) => {
        #[doc = $doc]
        #[pyclass(name = $py, module = "pushpy", frozen)]
        #[derive(Clone)]
        pub struct $rust {
            pub inner: Model,
        }

        #[pymethods]
        impl $rust {
            #[new]
            #[pyo3(signature = (slider = None, **kwargs))]
            fn new(slider: Option<PyRef<'_, PySlider>>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(Self { inner: build_model($kind, slider.as_deref(), kwargs)? })
            }

            /// `"point"` or `"line"`.
            #[getter]
            fn kind(&self) -> &'static str {
                self.inner.kind().name()
            }
            #[getter]
            fn nu(&self) -> usize {
                self.inner.nu()
            }
            #[getter]
            fn n_contacts(&self) -> usize {
                self.inner.n_contacts()
            }
            #[getter]
            fn p_max(&self) -> f64 {
                self.inner.p_max()
            }
            #[getter]
            fn mu_p(&self) -> f64 {
                self.inner.pusher().mu_p
            }
            #[getter]
            fn slider(&self) -> PySlider {
                PySlider::of(*self.inner.slider())
            }
            /// The pusher parameters as a dict (`kind`, `mu_p`, `line_width`).
            #[getter]
            fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                to_py(py, self.inner.pusher())
            }

            /// `f(x, u)`; rows of `x` (4) and `u` (nu) may be stacked.
            fn f<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
            ) -> PyResult<Bound<'py, PyAny>> {
                ModelOps(&self.inner).map_rows(py, x, u, |m, x, u| m.f(x, u).into())
            }

            /// Body twist `t = A w`.
            fn twist<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
            ) -> PyResult<Bound<'py, PyAny>> {
                ModelOps(&self.inner).map_rows(py, x, u, |m, x, u| m.twist(x[3], u).into())
            }

            /// Body wrench `w`.
            fn wrench<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
            ) -> PyResult<Bound<'py, PyAny>> {
                ModelOps(&self.inner).map_rows(py, x, u, |m, x, u| m.wrench(x[3], u).into())
            }

            /// World pusher velocity `[v_x, v_y, ω]` implied by `(x, u)`.
            fn pusher_velocity<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
            ) -> PyResult<Bound<'py, PyAny>> {
                ModelOps(&self.inner).map_rows(py, x, u, |m, x, u| m.pusher_velocity(x, u).into())
            }

            /// `(∂f/∂x, ∂f/∂u)` at `(x, u)`.
            fn jacobians<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
            ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
                ModelOps(&self.inner).jacobians(py, x, u)
            }

            /// Largest violation of the mode's constraints (`<= 0`: admissible); `mode=None`
            /// checks the friction cone only.
            #[pyo3(signature = (u, mode = None))]
            fn mode_violation(&self, u: &Bound<'_, PyAny>, mode: Option<&Bound<'_, PyAny>>) -> PyResult<f64> {
                let us = FloatArray::new(u, "u")?.vector("u", self.inner.nu())?;
                Ok(self.inner.mode_violation(&us, parse_mode(mode)?))
            }

            /// Nominal sticking `(p*, u*)` for speed `v` and path curvature `kappa`.
            #[pyo3(signature = (speed, curvature, curvature_rate = 0.0))]
            fn nominal_input<'py>(
                &self,
                py: Python<'py>,
                speed: f64,
                curvature: f64,
                curvature_rate: f64,
            ) -> PushResult<(f64, Bound<'py, PyArray1<f64>>)> {
                for (n, v) in [("speed", speed), ("curvature", curvature), ("curvature_rate", curvature_rate)] {
                    pushcore::error::check_finite(if n == "speed" { "speed" } else { "curvature" }, v)?;
                }
                let (p, u) = self.inner.nominal_input(speed, curvature, curvature_rate);
                Ok((p, PyArray1::from_slice(py, &u[..self.inner.nu()])))
            }

            fn __repr__(&self) -> String {
                format!("{}(mu_p={}, slider={:?})", $py, self.inner.pusher().mu_p, self.inner.slider().params())
            }
        }
    };
}

pusher_class!(PyPointPusher, "PointPusher", PusherKind::Point, "A point pusher on a slider (the paper's case A).");
pusher_class!(
    PyLinePusher,
    "LinePusher",
    PusherKind::Line,
    "A line pusher (two rigid contacts) on a slider (the paper's case B)."
);

/// Extracts the model of a `PointPusher` or `LinePusher` argument.
pub fn model_arg(obj: &Bound<'_, PyAny>) -> PyResult<Model> {
    if let Ok(p) = obj.cast::<PyPointPusher>() {
        return Ok(p.get().inner);
    }
    if let Ok(p) = obj.cast::<PyLinePusher>() {
        return Ok(p.get().inner);
    }
    if let Ok(s) = obj.extract::<String>() {
        return PusherKind::parse(&s).map(Model::paper).map_err(|e| settings_err(e.to_string()));
    }
    Err(input_err("pusher must be a PointPusher, a LinePusher, \"point\" or \"line\""))
}

/// The model of an optional pusher argument; the paper's point pusher when absent.
pub fn model_or_point(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Model> {
    obj.map_or_else(|| Ok(Model::paper(PusherKind::Point)), model_arg)
}
