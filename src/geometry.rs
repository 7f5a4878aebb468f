//! Body geometry: boxes, spheres and closed triangle meshes (PHYSICS.md §2
//! "Fluid–structure interaction"). Each shape gives its signed distance and outward normal
//! at a point (which lattice points become a body's boundary particles), its mass
//! properties per unit density, and surface samples with normals at a given spacing (the
//! thesis' "spherical decomposition", Eq. 113: a particle at the centre of each surface
//! triangle, carrying the triangle's normal).
//!
//! Points are 3-vectors in every dimension: a 2-D shape lies in z = 0 and is a slab one
//! metre deep, a 1-D shape lies on the x axis with a unit cross-section.

use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::path::Path;

pub type V3 = Vector3<f64>;

/// Mass properties per unit density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Volume, m³ (area × 1 m in 2-D, length × 1 m² in 1-D).
    pub volume: f64,
    pub center: V3,
    /// Inertia tensor about `center`, m⁵ (times the density: kg m²).
    pub inertia: Matrix3<f64>,
}

/// A closed, consistently oriented triangle mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<V3>,
    pub triangles: Vec<[usize; 3]>,
}

/// Largest triangle count a mesh may have.
pub const MAX_TRIANGLES: usize = 2_000_000;

impl Mesh {
    /// Parses an STL (binary or ASCII) or OBJ file's bytes (by the name's extension),
    /// scaled and offset. Materials an OBJ names are ignored.
    pub fn parse(bytes: &[u8], shown: &str, scale: f64, offset: V3) -> Result<Mesh, String> {
        let ext = Path::new(shown)
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        let (vertices, triangles): (Vec<[f64; 3]>, Vec<[usize; 3]>) = match ext.as_deref() {
            Some("stl") => {
                let mut cursor = std::io::Cursor::new(bytes);
                let mesh = stl_io::read_stl(&mut cursor)
                    .map_err(|e| format!("{shown} is not a readable STL file: {e}"))?;
                (
                    mesh.vertices
                        .iter()
                        .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
                        .collect(),
                    mesh.faces.iter().map(|f| f.vertices).collect(),
                )
            }
            Some("obj") => {
                let options = tobj::LoadOptions {
                    triangulate: true,
                    single_index: true,
                    ..Default::default()
                };
                let mut reader = std::io::BufReader::new(std::io::Cursor::new(bytes));
                let (models, _) = tobj::load_obj_buf(&mut reader, &options, |_| {
                    Err(tobj::LoadError::OpenFileFailed)
                })
                .map_err(|e| format!("{shown} is not a readable OBJ file: {e}"))?;
                let mut vertices = Vec::new();
                let mut triangles = Vec::new();
                for m in &models {
                    let base = vertices.len();
                    vertices.extend(
                        m.mesh
                            .positions
                            .chunks_exact(3)
                            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]),
                    );
                    triangles.extend(m.mesh.indices.chunks_exact(3).map(|t| {
                        [
                            base + t[0] as usize,
                            base + t[1] as usize,
                            base + t[2] as usize,
                        ]
                    }));
                }
                (vertices, triangles)
            }
            _ => {
                return Err(format!(
                    "{shown}: a mesh file must end in .stl or .obj (got {})",
                    ext.as_deref().unwrap_or("no extension")
                ));
            }
        };
        let vertices: Vec<[f64; 3]> = vertices
            .iter()
            .map(|v| std::array::from_fn(|d| v[d] * scale + offset[d]))
            .collect();
        Mesh::new(&vertices, &triangles).map_err(|e| format!("{shown}: {e}"))
    }

    /// A mesh from vertex coordinates and index triples, welding vertices that coincide
    /// (STL repeats them per triangle) and checking it is a closed, outward-oriented
    /// surface without degenerate triangles.
    pub fn new(vertices: &[[f64; 3]], triangles: &[[usize; 3]]) -> Result<Mesh, String> {
        if triangles.is_empty() {
            return Err("the mesh has no triangles".into());
        }
        if triangles.len() > MAX_TRIANGLES {
            return Err(format!(
                "the mesh has {} triangles; at most {MAX_TRIANGLES} are taken",
                triangles.len()
            ));
        }
        for (i, v) in vertices.iter().enumerate() {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(format!("vertex {i} has a coordinate that is not finite"));
            }
        }
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&k) = tri.iter().find(|&&k| k >= vertices.len()) {
                return Err(format!(
                    "triangle {t} names vertex {k}, but there are {} vertices",
                    vertices.len()
                ));
            }
        }
        // Weld: identical coordinates are one vertex.
        let mut index: HashMap<[u64; 3], usize> = HashMap::new();
        let mut welded = Vec::new();
        let remap: Vec<usize> = vertices
            .iter()
            .map(|v| {
                let key = v.map(|x| (x + 0.0).to_bits());
                *index.entry(key).or_insert_with(|| {
                    welded.push(V3::new(v[0], v[1], v[2]));
                    welded.len() - 1
                })
            })
            .collect();
        let mesh = Mesh {
            vertices: welded,
            triangles: triangles.iter().map(|t| t.map(|k| remap[k])).collect(),
        };
        mesh.check()?;
        Ok(mesh)
    }

    fn corners(&self, t: usize) -> [V3; 3] {
        self.triangles[t].map(|k| self.vertices[k])
    }

    /// Twice the area vector of triangle t (its normal times twice its area).
    fn area_vector(&self, t: usize) -> V3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(&(c - a))
    }

    /// Lower and upper corners of the bounding box.
    pub fn bounds(&self) -> (V3, V3) {
        let mut lo = V3::repeat(f64::INFINITY);
        let mut hi = V3::repeat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// Closed (every edge shared by exactly two triangles), consistently oriented (the two
    /// use the edge in opposite directions), no degenerate triangle, positive volume
    /// (normals outward).
    fn check(&self) -> Result<(), String> {
        let (lo, hi) = self.bounds();
        let size = (hi - lo).norm();
        if size == 0.0 {
            return Err("all vertices coincide".into());
        }
        for t in 0..self.triangles.len() {
            let [i, j, k] = self.triangles[t];
            let area = 0.5 * self.area_vector(t).norm();
            if i == j || j == k || i == k || area <= 1e-12 * size * size {
                return Err(format!(
                    "triangle {t} is degenerate (area {area:.3e} m², corners at {:?})",
                    self.corners(t).map(|v| [v.x, v.y, v.z])
                ));
            }
        }
        // Directed edges: each must appear once, and its reverse once.
        let mut directed: HashMap<(usize, usize), usize> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            for e in 0..3 {
                let edge = (tri[e], tri[(e + 1) % 3]);
                if let Some(other) = directed.insert(edge, t) {
                    return Err(format!(
                        "triangles {other} and {t} run along the edge from vertex {} to {} in \
                         the same direction: the mesh is not consistently oriented (or an edge \
                         is shared by more than two triangles)",
                        edge.0, edge.1
                    ));
                }
            }
        }
        let open = directed
            .keys()
            .filter(|(a, b)| !directed.contains_key(&(*b, *a)))
            .count();
        if open > 0 {
            // The lowest-numbered open edge, so the message is the same every time.
            let &(a, b) = directed
                .keys()
                .filter(|(a, b)| !directed.contains_key(&(*b, *a)))
                .min()
                .expect("counted above");
            let (pa, pb) = (self.vertices[a], self.vertices[b]);
            return Err(format!(
                "the mesh is not closed: {open} edge(s) belong to one triangle only (e.g. from \
                 {:?} to {:?}); a body needs a closed surface",
                [pa.x, pa.y, pa.z],
                [pb.x, pb.y, pb.z]
            ));
        }
        let volume = self.mass_properties().volume;
        if volume <= 0.0 {
            return Err(format!(
                "the mesh's normals point inward (its signed volume is {volume:.4e} m³): list \
                 each triangle's corners counter-clockwise seen from outside"
            ));
        }
        Ok(())
    }

    /// Surface area, m².
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| 0.5 * self.area_vector(t).norm())
            .sum()
    }

    /// Volume, centre and inertia by the divergence theorem over tetrahedra from the origin:
    /// ∫ x xᵀ dV over the tetrahedron (0, a, b, c) is det[a b c]/120 (Σ vᵢvᵢᵀ + s sᵀ), s = a+b+c.
    pub fn mass_properties(&self) -> MassProperties {
        let (mut volume, mut first, mut second) = (0.0, V3::zeros(), Matrix3::zeros());
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            let det = a.dot(&b.cross(&c));
            let s = a + b + c;
            volume += det / 6.0;
            first += s * (det / 24.0);
            second +=
                (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
                    * (det / 120.0);
        }
        let center = first / volume;
        let about_center = second - center * center.transpose() * volume;
        MassProperties {
            volume,
            center,
            inertia: Matrix3::identity() * about_center.trace() - about_center,
        }
    }

    /// Whether p is inside: the generalised winding number (sum of the solid angles the
    /// triangles subtend at p, over 4π) is 1 inside and 0 outside a closed surface.
    pub fn contains(&self, p: &V3) -> bool {
        let mut omega = 0.0;
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t).map(|v| v - p);
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let num = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + a.dot(&c) * lb + b.dot(&c) * la;
            omega += 2.0 * num.atan2(den);
        }
        omega / (4.0 * std::f64::consts::PI) > 0.5
    }

    /// Distance from p to the surface and the outward unit normal there.
    pub fn closest(&self, p: &V3) -> (f64, V3) {
        let mut best = (f64::INFINITY, V3::z(), 0usize);
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            let q = closest_on_triangle(p, &a, &b, &c);
            let d = (p - q).norm();
            if d < best.0 {
                best = (d, q, t);
            }
        }
        let (d, q, t) = best;
        let face = self.area_vector(t).normalize();
        // Away from edges the normal is the face's; nearer an edge or corner the direction
        // from the surface point, signed to point out.
        let normal = if d > 1e-12 {
            let dir = (p - q) / d;
            if dir.dot(&face) >= 0.0 { dir } else { -dir }
        } else {
            face
        };
        (d, normal)
    }

    /// Surface samples at about one per spacing² (Eq. 113): each triangle is split into k²
    /// similar sub-triangles, k = max(1, round(√area / spacing)), one sample at each
    /// sub-triangle's centroid with the face's normal; samples closer than half a spacing to
    /// an earlier one merge into it (fine meshes).
    pub fn surface_samples(&self, spacing: f64) -> Vec<(V3, V3)> {
        let mut out: Vec<(V3, V3)> = Vec::new();
        let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        let r_merge = 0.5 * spacing;
        let key = |x: &V3| x.map(|c| (c / r_merge).floor() as i64);
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            let n = self.area_vector(t).normalize();
            let area = 0.5 * self.area_vector(t).norm();
            let k = ((area.sqrt() / spacing).round() as usize).max(1);
            let (e1, e2) = ((b - a) / k as f64, (c - a) / k as f64);
            for i in 0..k {
                for j in 0..k - i {
                    let base = a + e1 * i as f64 + e2 * j as f64;
                    let mut centroids = vec![base + (e1 + e2) / 3.0];
                    if i + j + 1 < k {
                        centroids.push(base + (e1 + e2) * (2.0 / 3.0));
                    }
                    for x in centroids {
                        let kx = key(&x);
                        let near = (-1..=1).any(|dx| {
                            (-1..=1).any(|dy| {
                                (-1..=1).any(|dz| {
                                    cells
                                        .get(&[kx[0] + dx, kx[1] + dy, kx[2] + dz])
                                        .is_some_and(|list| {
                                            list.iter().any(|&s| (out[s].0 - x).norm() < r_merge)
                                        })
                                })
                            })
                        });
                        if !near {
                            cells
                                .entry([kx[0], kx[1], kx[2]])
                                .or_default()
                                .push(out.len());
                            out.push((x, n));
                        }
                    }
                }
            }
        }
        out
    }
}

/// Closest point to p on triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: &V3, a: &V3, b: &V3, c: &V3) -> V3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// A unit-free icosphere: the icosahedron's faces split `subdivisions` times, vertices
/// pushed onto the sphere (outward normals).
pub fn icosphere(center: V3, radius: f64, subdivisions: usize) -> Mesh {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<V3> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .iter()
    .map(|v| V3::new(v[0], v[1], v[2]).normalize())
    .collect();
    let mut triangles: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
        let mut midpoint = |i: usize, j: usize, vertices: &mut Vec<V3>| {
            *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                vertices.push(((vertices[i] + vertices[j]) / 2.0).normalize());
                vertices.len() - 1
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let ab = midpoint(a, b, &mut vertices);
            let bc = midpoint(b, c, &mut vertices);
            let ca = midpoint(c, a, &mut vertices);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    Mesh {
        vertices: vertices.iter().map(|v| center + v * radius).collect(),
        triangles,
    }
}

/// The 12 triangles of a box, outward.
pub fn box_mesh(lo: V3, hi: V3) -> Mesh {
    let corner = |i: usize| {
        V3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    Mesh {
        vertices: (0..8).map(corner).collect(),
        triangles: vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ],
    }
}

/// A body's shape, in the scene's axes at the start.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Box { lo: V3, hi: V3 },
    Sphere { center: V3, radius: f64 },
    Mesh(Mesh),
}

impl Shape {
    /// Signed distance to the surface (negative inside) and the outward normal, in `dims`.
    pub fn signed_distance(&self, p: &V3, dims: usize) -> (f64, V3) {
        match self {
            Shape::Box { lo, hi } => {
                let c = (lo + hi) / 2.0;
                let half = (hi - lo) / 2.0;
                let q: Vec<f64> = (0..dims).map(|d| (p[d] - c[d]).abs() - half[d]).collect();
                let sign = |d: usize| if p[d] >= c[d] { 1.0 } else { -1.0 };
                let outside: f64 = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
                if outside > 0.0 {
                    let mut n = V3::zeros();
                    for d in 0..dims {
                        n[d] = sign(d) * q[d].max(0.0) / outside;
                    }
                    (outside, n)
                } else {
                    let (d, &m) = q
                        .iter()
                        .enumerate()
                        .max_by(|a, b| a.1.total_cmp(b.1))
                        .expect("dims ≥ 1");
                    let mut n = V3::zeros();
                    n[d] = sign(d);
                    (m, n)
                }
            }
            Shape::Sphere { center, radius } => {
                let mut r = p - center;
                for d in dims..3 {
                    r[d] = 0.0;
                }
                let dist = r.norm();
                let n = if dist > 0.0 { r / dist } else { V3::x() };
                (dist - radius, n)
            }
            Shape::Mesh(mesh) => {
                let (d, n) = mesh.closest(p);
                if mesh.contains(p) { (-d, n) } else { (d, n) }
            }
        }
    }

    /// Lower and upper corners of the bounding box (0 past `dims`).
    pub fn bounds(&self, dims: usize) -> (V3, V3) {
        let (mut lo, mut hi) = match self {
            Shape::Box { lo, hi } => (*lo, *hi),
            Shape::Sphere { center, radius } => {
                (center - V3::repeat(*radius), center + V3::repeat(*radius))
            }
            Shape::Mesh(mesh) => mesh.bounds(),
        };
        for d in dims..3 {
            lo[d] = 0.0;
            hi[d] = 0.0;
        }
        (lo, hi)
    }

    /// Mass properties per unit density in `dims` (a 2-D shape is a slab 1 m deep: its
    /// inertia about z is the polar moment of its area).
    pub fn mass_properties(&self, dims: usize) -> MassProperties {
        use std::f64::consts::PI;
        match self {
            Shape::Box { lo, hi } => {
                let e = hi - lo;
                let center = (lo + hi) / 2.0;
                let volume: f64 = (0..dims).map(|d| e[d]).product();
                // Second moments ∫ x_d² about the centre per axis (0 past dims).
                let m2: Vec<f64> = (0..3)
                    .map(|d| {
                        if d < dims {
                            volume * e[d] * e[d] / 12.0
                        } else {
                            0.0
                        }
                    })
                    .collect();
                MassProperties {
                    volume,
                    center,
                    inertia: Matrix3::from_diagonal(&V3::new(
                        m2[1] + m2[2],
                        m2[0] + m2[2],
                        m2[0] + m2[1],
                    )),
                }
            }
            Shape::Sphere { center, radius } => {
                let r = *radius;
                let (volume, second) = match dims {
                    1 => (2.0 * r, [2.0 * r.powi(3) / 3.0, 0.0, 0.0]),
                    2 => {
                        let a = PI * r * r;
                        (a, [a * r * r / 4.0, a * r * r / 4.0, 0.0])
                    }
                    _ => {
                        let v = 4.0 / 3.0 * PI * r.powi(3);
                        let m = v * r * r / 5.0;
                        (v, [m, m, m])
                    }
                };
                MassProperties {
                    volume,
                    center: *center,
                    inertia: Matrix3::from_diagonal(&V3::new(
                        second[1] + second[2],
                        second[0] + second[2],
                        second[0] + second[1],
                    )),
                }
            }
            Shape::Mesh(mesh) => mesh.mass_properties(),
        }
    }

    /// Surface samples with outward normals at about `spacing` apart: 1-D the two ends, 2-D
    /// points along the outline, 3-D the mesh's (a box's or icosphere's) Eq. 113 samples.
    pub fn surface_samples(&self, dims: usize, spacing: f64) -> Vec<(V3, V3)> {
        use std::f64::consts::PI;
        match (dims, self) {
            (1, _) => {
                let (lo, hi) = self.bounds(1);
                vec![(lo, -V3::x()), (hi, V3::x())]
            }
            (2, Shape::Box { lo, hi }) => {
                let mut out = Vec::new();
                let corners = [
                    V3::new(lo.x, lo.y, 0.0),
                    V3::new(hi.x, lo.y, 0.0),
                    V3::new(hi.x, hi.y, 0.0),
                    V3::new(lo.x, hi.y, 0.0),
                ];
                for k in 0..4 {
                    let (a, b) = (corners[k], corners[(k + 1) % 4]);
                    let edge = b - a;
                    let n = V3::new(edge.y, -edge.x, 0.0).normalize();
                    let m = ((edge.norm() / spacing).round() as usize).max(1);
                    for i in 0..m {
                        out.push((a + edge * ((i as f64 + 0.5) / m as f64), n));
                    }
                }
                out
            }
            (2, Shape::Sphere { center, radius }) => {
                let m = ((2.0 * PI * radius / spacing).round() as usize).max(3);
                (0..m)
                    .map(|i| {
                        let phi = 2.0 * PI * (i as f64 + 0.5) / m as f64;
                        let n = V3::new(phi.cos(), phi.sin(), 0.0);
                        (V3::new(center.x, center.y, 0.0) + n * *radius, n)
                    })
                    .collect()
            }
            (_, Shape::Box { lo, hi }) => box_mesh(*lo, *hi).surface_samples(spacing),
            (_, Shape::Sphere { center, radius }) => {
                // Fine enough that the facets stay within a hundredth of a spacing of the sphere.
                let mut level = 0;
                while level < 7
                    && radius * (1.0 - (PI / (5.0 * 2f64.powi(level))).cos()) > 0.01 * spacing
                {
                    level += 1;
                }
                icosphere(*center, *radius, level as usize).surface_samples(spacing)
            }
            (_, Shape::Mesh(mesh)) => mesh.surface_samples(spacing),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: the closed forms of a box (V = abc, I_xx = V(b² + c²)/12) and a sphere;
    /// measure: relative error of the mesh integrals; tolerance 1e-12 for the box (exact),
    /// 2 % for the level-4 icosphere (its facets cut inside the sphere).
    #[test]
    fn mesh_mass_properties_match_closed_forms() {
        let lo = V3::new(0.1, -0.2, 0.3);
        let hi = V3::new(0.5, 0.4, 0.5);
        let exact = Shape::Box { lo, hi }.mass_properties(3);
        let mesh = box_mesh(lo, hi).mass_properties();
        assert!(
            (mesh.volume - exact.volume).abs() < 1e-12,
            "{mesh:?} vs {exact:?}"
        );
        assert!((mesh.center - exact.center).norm() < 1e-12);
        assert!((mesh.inertia - exact.inertia).norm() < 1e-12 * exact.inertia.norm());
        let c = V3::new(1.0, 2.0, 3.0);
        let sphere = Shape::Sphere {
            center: c,
            radius: 0.5,
        }
        .mass_properties(3);
        let ico = icosphere(c, 0.5, 4).mass_properties();
        let dv = (ico.volume - sphere.volume).abs() / sphere.volume;
        let di = (ico.inertia - sphere.inertia).norm() / sphere.inertia.norm();
        assert!(
            dv < 0.02 && di < 0.02,
            "volume error {dv:.4}, inertia error {di:.4}"
        );
        assert!((ico.center - c).norm() < 1e-12);
    }

    /// Reference: a unit cube's signed distance is known in closed form at sample points;
    /// the winding number separates inside from outside.
    #[test]
    fn mesh_distance_and_inside_test() {
        let mesh = box_mesh(V3::zeros(), V3::repeat(1.0));
        let shape = Shape::Mesh(mesh.clone());
        let exact = Shape::Box {
            lo: V3::zeros(),
            hi: V3::repeat(1.0),
        };
        for p in [
            V3::new(0.5, 0.45, 0.3),
            V3::new(0.9, 0.5, 0.2),
            V3::new(1.3, 0.5, 0.5),
            V3::new(1.3, 1.4, -0.2),
            V3::new(-0.1, 0.05, 0.5),
        ] {
            let (d, n) = shape.signed_distance(&p, 3);
            let (de, ne) = exact.signed_distance(&p, 3);
            assert!((d - de).abs() < 1e-12, "at {p:?}: {d} vs {de}");
            assert!((n - ne).norm() < 1e-9, "at {p:?}: {n:?} vs {ne:?}");
        }
    }

    #[test]
    fn bad_meshes_are_named() {
        let cube = box_mesh(V3::zeros(), V3::repeat(1.0));
        let v: Vec<[f64; 3]> = cube.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
        let open = Mesh::new(&v, &cube.triangles[1..]).unwrap_err();
        assert!(open.contains("not closed"), "{open}");
        let inverted: Vec<[usize; 3]> = cube.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
        let e = Mesh::new(&v, &inverted).unwrap_err();
        assert!(e.contains("inward"), "{e}");
        let mut flipped = cube.triangles.clone();
        flipped[0] = [flipped[0][0], flipped[0][2], flipped[0][1]];
        let e = Mesh::new(&v, &flipped).unwrap_err();
        assert!(e.contains("consistently oriented"), "{e}");
        let mut degenerate = cube.triangles.clone();
        degenerate.push([0, 0, 1]);
        let e = Mesh::new(&v, &degenerate).unwrap_err();
        assert!(e.contains("degenerate"), "{e}");
        let e = Mesh::new(&v, &[[0, 1, 99]]).unwrap_err();
        assert!(e.contains("vertex 99"), "{e}");
    }
}
