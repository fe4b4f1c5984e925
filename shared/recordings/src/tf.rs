//! A transform tree over time, as tf2 keeps one: links between frames keyed
//! by (parent, child), each a time series of samples or one static
//! transform, and lookups that compose the chain between two frames at a
//! time. Plain library code: it knows nothing of MCAP or ROS messages.
//!
//! Semantics (those of tf2's `lookupTransform`, unless said otherwise):
//! * a dynamic link is interpolated at the lookup time, translation
//!   linearly, rotation by slerp (full 3D quaternions are kept, so a laser
//!   mounted tilted or upside down composes correctly; the result is reduced
//!   to the planar x, y, yaw at the end);
//! * a static link holds for the whole recording, whatever its stamp;
//! * a dynamic link may be used up to [`TfBuffer::max_extrapolation_ns`]
//!   before its first or after its last sample, holding the end sample
//!   (tf2's default, and ours, is 0: no extrapolation);
//! * a frame has one parent: a transform naming a new parent for a child
//!   replaces the old link (the tree is whatever the latest message says).

use std::collections::{HashMap, VecDeque};

use geometry::Pose2;

/// A rigid transform in 3D: `p_parent = rotation * p_child + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform3 {
    pub translation: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Transform3 {
    pub const IDENTITY: Transform3 = Transform3 {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A planar transform: translation (x, y), rotation `yaw` about +z.
    pub fn planar(x: f64, y: f64, yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Transform3 {
            translation: [x, y, 0.0],
            rotation: [0.0, 0.0, s, c],
        }
    }

    /// `self ∘ other`: first `other`, then `self` (parent←mid ∘ mid←child).
    pub fn compose(&self, other: &Transform3) -> Transform3 {
        let r = quat_mul(self.rotation, other.rotation);
        let t = rotate(self.rotation, other.translation);
        Transform3 {
            translation: [
                t[0] + self.translation[0],
                t[1] + self.translation[1],
                t[2] + self.translation[2],
            ],
            rotation: r,
        }
    }

    pub fn inverse(&self) -> Transform3 {
        let q = self.rotation;
        let conj = [-q[0], -q[1], -q[2], q[3]];
        let t = rotate(conj, self.translation);
        Transform3 {
            translation: [-t[0], -t[1], -t[2]],
            rotation: conj,
        }
    }

    /// The planar part: x, y and the heading about +z.
    pub fn to_pose2(&self) -> Pose2 {
        let [x, y, z, w] = self.rotation;
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        Pose2::new(self.translation[0], self.translation[1], yaw)
    }

    pub fn is_finite(&self) -> bool {
        self.translation.iter().all(|v| v.is_finite())
            && self.rotation.iter().all(|v| v.is_finite())
    }
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// `q * v * q⁻¹` for a unit quaternion `q`.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [qx, qy, qz, qw] = q;
    // t = 2 q_vec × v; v' = v + w t + q_vec × t
    let tx = 2.0 * (qy * v[2] - qz * v[1]);
    let ty = 2.0 * (qz * v[0] - qx * v[2]);
    let tz = 2.0 * (qx * v[1] - qy * v[0]);
    [
        v[0] + qw * tx + (qy * tz - qz * ty),
        v[1] + qw * ty + (qz * tx - qx * tz),
        v[2] + qw * tz + (qx * ty - qy * tx),
    ]
}

/// Spherical linear interpolation along the shorter arc (as tf2's `slerp`).
fn slerp(a: [f64; 4], b: [f64; 4], f: f64) -> [f64; 4] {
    let mut dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let mut b = b;
    if dot < 0.0 {
        dot = -dot;
        b = [-b[0], -b[1], -b[2], -b[3]];
    }
    let (wa, wb) = if dot > 1.0 - 1e-12 {
        // Nearly the same rotation: the sine below would vanish.
        (1.0 - f, f)
    } else {
        let theta = dot.min(1.0).acos();
        let s = theta.sin();
        (((1.0 - f) * theta).sin() / s, (f * theta).sin() / s)
    };
    let q = [
        wa * a[0] + wb * b[0],
        wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2],
        wa * a[3] + wb * b[3],
    ];
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

fn interpolate(a: &Transform3, b: &Transform3, f: f64) -> Transform3 {
    let lerp = |i: usize| a.translation[i] + f * (b.translation[i] - a.translation[i]);
    Transform3 {
        translation: [lerp(0), lerp(1), lerp(2)],
        rotation: slerp(a.rotation, b.rotation, f),
    }
}

/// Seconds, for messages.
fn secs(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// Why a lookup failed, naming the frames and the link at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    #[error("no transform names frame `{frame}`")]
    UnknownFrame { frame: String },
    #[error("`{target}` is not connected to `{fixed}`")]
    NotConnected { fixed: String, target: String },
    #[error("the parents of `{frame}` form a loop")]
    Loop { frame: String },
    /// The lookup time is beyond the samples of a dynamic link (by more than
    /// the extrapolation allowed).
    #[error(
        "no transform from `{fixed}` to `{target}` at t = {:.3} s: `{parent} → {child}` {} at {:.3} s",
        secs(*t_ns),
        if *after_last { "ends" } else { "starts" },
        secs(if *after_last { *last_ns } else { *first_ns })
    )]
    Extrapolation {
        fixed: String,
        target: String,
        t_ns: u64,
        parent: String,
        child: String,
        first_ns: u64,
        last_ns: u64,
        /// `true`: `t_ns` is after the link's last sample (a later sample may
        /// still come); `false`: before its first.
        after_last: bool,
    },
}

/// Index of a frame in a [`TfBuffer`].
type FrameIndex = u32;

#[derive(Debug, Clone)]
enum Samples {
    Static(Transform3),
    /// Sorted by stamp, stamps distinct.
    Dynamic(VecDeque<(u64, Transform3)>),
}

#[derive(Debug, Clone)]
struct Frame {
    name: String,
    /// The link to the parent: (parent, transform parent ← this frame).
    parent: Option<(FrameIndex, Samples)>,
}

/// The link failed at time t: which way.
enum LinkMiss {
    Before,
    After,
}

/// Transforms between frames over time; see the module documentation.
#[derive(Debug, Clone, Default)]
pub struct TfBuffer {
    frames: Vec<Frame>,
    index: HashMap<String, FrameIndex>,
    /// How far (ns) a dynamic link may be used before its first or after its
    /// last sample, holding that sample. 0 (tf2's behaviour) by default.
    pub max_extrapolation_ns: u64,
    /// Bumped when the tree's shape changes (a frame, a link, a parent, a
    /// static transform), not when a sample is added.
    shape: u64,
}

/// Longest parent chain walked before a lookup gives up with
/// [`TfError::Loop`] (real trees are a handful of links deep).
const MAX_DEPTH: usize = 64;

impl TfBuffer {
    pub fn new() -> Self {
        Self::default()
    }

    /// The frame named `name`. A robot's tree has a handful of frames:
    /// comparing names beats hashing one (SipHash) on every transform and
    /// every lookup; the map serves big trees.
    fn find(&self, name: &str) -> Option<FrameIndex> {
        if self.frames.len() <= 16 {
            return self
                .frames
                .iter()
                .position(|f| f.name == name)
                .map(|i| i as FrameIndex);
        }
        self.index.get(name).copied()
    }

    fn intern(&mut self, name: &str) -> FrameIndex {
        if let Some(i) = self.find(name) {
            return i;
        }
        let i = self.frames.len() as FrameIndex;
        self.shape += 1;
        self.frames.push(Frame {
            name: name.to_string(),
            parent: None,
        });
        self.index.insert(name.to_string(), i);
        i
    }

    /// Whether some transform names `frame` (as parent or child).
    pub fn has_frame(&self, frame: &str) -> bool {
        self.find(frame).is_some()
    }

    /// Number of links (frames with a parent).
    pub fn links(&self) -> usize {
        self.frames.iter().filter(|f| f.parent.is_some()).count()
    }

    /// Samples held over all dynamic links.
    pub fn samples(&self) -> usize {
        self.frames
            .iter()
            .map(|f| match &f.parent {
                Some((_, Samples::Dynamic(s))) => s.len(),
                _ => 0,
            })
            .sum()
    }

    /// Sets the static transform `parent ← child`, valid at every time.
    pub fn set_static(&mut self, parent: &str, child: &str, transform: Transform3) {
        let p = self.intern(parent);
        let c = self.intern(child);
        self.frames[c as usize].parent = Some((p, Samples::Static(transform)));
        self.shape += 1;
    }

    /// Changes when the tree's shape does (frames, links, parents, static
    /// transforms) but not with new samples of its dynamic links: a lookup
    /// that failed for its shape may succeed once this changed.
    pub fn shape(&self) -> u64 {
        self.shape
    }

    /// Adds the sample `parent ← child` at `stamp_ns`. A sample at a stamp
    /// already held replaces it; one out of order is put in its place.
    pub fn set_dynamic(&mut self, parent: &str, child: &str, stamp_ns: u64, transform: Transform3) {
        let p = self.intern(parent);
        let c = self.intern(child);
        let link = &mut self.frames[c as usize].parent;
        let samples = match link {
            Some((q, Samples::Dynamic(s))) if *q == p => s,
            _ => {
                // A new link, a new parent, or a static link turned dynamic.
                self.shape += 1;
                *link = Some((p, Samples::Dynamic(VecDeque::new())));
                match link {
                    Some((_, Samples::Dynamic(s))) => s,
                    _ => unreachable!("just set"),
                }
            }
        };
        match samples.back() {
            None => samples.push_back((stamp_ns, transform)),
            Some(&(last, _)) if stamp_ns > last => samples.push_back((stamp_ns, transform)),
            _ => {
                let at = samples.partition_point(|(s, _)| *s < stamp_ns);
                if samples.get(at).is_some_and(|(s, _)| *s == stamp_ns) {
                    samples[at].1 = transform;
                } else {
                    samples.insert(at, (stamp_ns, transform));
                }
            }
        }
    }

    /// Drops the dynamic samples no lookup at or after `before_ns` needs:
    /// all but the last one before it, on every link.
    pub fn forget_before(&mut self, before_ns: u64) {
        for f in &mut self.frames {
            if let Some((_, Samples::Dynamic(s))) = &mut f.parent {
                let older = s.partition_point(|(t, _)| *t < before_ns);
                if older > 1 {
                    s.drain(..older - 1);
                }
            }
        }
    }

    /// The stamp of the last sample of every dynamic link between `fixed`
    /// and `target`, the earliest of them (`None`: no dynamic link, or no
    /// chain).
    pub fn chain_end_ns(&self, fixed: &str, target: &str) -> Option<u64> {
        self.chain_end(fixed, target).map(|(t, _)| t)
    }

    /// [`chain_end_ns`](Self::chain_end_ns), and the child frame of the
    /// link that ends first.
    pub fn chain_end(&self, fixed: &str, target: &str) -> Option<(u64, &str)> {
        let chain = self.resolve(fixed, target).ok()?;
        self.resolved_chain_end(&chain)
    }

    /// The links between `fixed` and `target` in the tree as it is now,
    /// for lookups of many times along them without finding the frames and
    /// walking the tree each time: valid while [`shape`](Self::shape) stays
    /// (see [`is_current`](Self::is_current)).
    pub fn resolve(&self, fixed: &str, target: &str) -> Result<ResolvedChain, TfError> {
        let index = |name: &str| {
            self.find(name).ok_or_else(|| TfError::UnknownFrame {
                frame: name.to_string(),
            })
        };
        let (f, t) = (index(fixed)?, index(target)?);
        let (up_target, up_fixed) = if f == t {
            (Chain::default(), Chain::default())
        } else {
            self.chains(f, t)?
        };
        Ok(ResolvedChain {
            fixed: f,
            target: t,
            up_target,
            up_fixed,
            shape: self.shape,
        })
    }

    /// Whether `chain` was resolved in the tree's present shape.
    pub fn is_current(&self, chain: &ResolvedChain) -> bool {
        chain.shape == self.shape
    }

    /// [`chain_end`](Self::chain_end) along a resolved chain.
    pub fn resolved_chain_end(&self, chain: &ResolvedChain) -> Option<(u64, &str)> {
        chain
            .up_target
            .iter()
            .chain(chain.up_fixed.iter())
            .filter_map(|&i| match &self.frames[i as usize].parent {
                Some((_, Samples::Dynamic(s))) => s.back().map(|(t, _)| (*t, i)),
                _ => None,
            })
            .min()
            .map(|(t, i)| (t, self.frames[i as usize].name.as_str()))
    }

    /// The frames whose links lead from `target` and from `fixed` up to
    /// their first common ancestor (that ancestor excluded).
    #[allow(clippy::type_complexity)]
    fn chains(&self, fixed: FrameIndex, target: FrameIndex) -> Result<(Chain, Chain), TfError> {
        let mut up_target = Chain::default();
        let mut at = target;
        loop {
            if at == fixed {
                // `fixed` is an ancestor of `target`.
                return Ok((up_target, Chain::default()));
            }
            match &self.frames[at as usize].parent {
                Some((p, _)) => {
                    if !up_target.push(at) {
                        return Err(self.loop_error(target));
                    }
                    at = *p;
                }
                None => break,
            }
        }
        // `at` is the root above `target`; climb from `fixed` until a frame
        // of the target's chain (or that root).
        let root = at;
        let mut up_fixed = Chain::default();
        let mut at = fixed;
        loop {
            if at == root {
                return Ok((up_target, up_fixed));
            }
            if let Some(k) = up_target.position(at) {
                up_target.truncate(k);
                return Ok((up_target, up_fixed));
            }
            match &self.frames[at as usize].parent {
                Some((p, _)) => {
                    if !up_fixed.push(at) {
                        return Err(self.loop_error(fixed));
                    }
                    at = *p;
                }
                None => {
                    return Err(TfError::NotConnected {
                        fixed: self.frames[fixed as usize].name.clone(),
                        target: self.frames[target as usize].name.clone(),
                    })
                }
            }
        }
    }

    fn loop_error(&self, frame: FrameIndex) -> TfError {
        TfError::Loop {
            frame: self.frames[frame as usize].name.clone(),
        }
    }

    /// The transform parent ← `frame` at `t_ns`.
    fn link_at(&self, frame: FrameIndex, t_ns: u64) -> Result<Transform3, (LinkMiss, u64, u64)> {
        let samples = match &self.frames[frame as usize].parent {
            Some((_, Samples::Static(tr))) => return Ok(*tr),
            Some((_, Samples::Dynamic(s))) => s,
            None => unreachable!("chains hold frames with a parent"),
        };
        let (Some(&(first, a)), Some(&(last, b))) = (samples.front(), samples.back()) else {
            unreachable!("a dynamic link holds at least one sample")
        };
        if t_ns <= first {
            return if first - t_ns <= self.max_extrapolation_ns {
                Ok(a)
            } else {
                Err((LinkMiss::Before, first, last))
            };
        }
        if t_ns >= last {
            return if t_ns - last <= self.max_extrapolation_ns {
                Ok(b)
            } else {
                Err((LinkMiss::After, first, last))
            };
        }
        // first < t < last: two samples bracket t.
        let i = samples.partition_point(|(s, _)| *s < t_ns);
        let (t1, b) = samples[i];
        if t1 == t_ns {
            return Ok(b);
        }
        let (t0, a) = samples[i - 1];
        let f = (t_ns - t0) as f64 / (t1 - t0) as f64;
        Ok(interpolate(&a, &b, f))
    }

    /// The pose of `target` in `fixed` at `t_ns`: the transform
    /// fixed ← target, composed along the tree and reduced to x, y, yaw.
    pub fn lookup(&self, fixed: &str, target: &str, t_ns: u64) -> Result<Pose2, TfError> {
        self.lookup_transform(fixed, target, t_ns)
            .map(|t| t.to_pose2())
    }

    /// [`lookup`](Self::lookup) in full 3D.
    pub fn lookup_transform(
        &self,
        fixed: &str,
        target: &str,
        t_ns: u64,
    ) -> Result<Transform3, TfError> {
        if fixed == target {
            return Ok(Transform3::IDENTITY);
        }
        let chain = self.resolve(fixed, target)?;
        self.lookup_resolved_transform(&chain, t_ns)
    }

    /// [`lookup`](Self::lookup) along a chain resolved in the tree's
    /// present shape (checked: `debug_assert`; see [`is_current`](Self::is_current)).
    pub fn lookup_resolved(&self, chain: &ResolvedChain, t_ns: u64) -> Result<Pose2, TfError> {
        self.lookup_resolved_transform(chain, t_ns)
            .map(|t| t.to_pose2())
    }

    fn lookup_resolved_transform(
        &self,
        chain: &ResolvedChain,
        t_ns: u64,
    ) -> Result<Transform3, TfError> {
        debug_assert!(self.is_current(chain), "a chain of another shape");
        let miss = |frame: FrameIndex, (how, first_ns, last_ns): (LinkMiss, u64, u64)| {
            let child = &self.frames[frame as usize];
            let parent = child.parent.as_ref().map(|(p, _)| *p).unwrap_or(frame);
            TfError::Extrapolation {
                fixed: self.frames[chain.fixed as usize].name.clone(),
                target: self.frames[chain.target as usize].name.clone(),
                t_ns,
                parent: self.frames[parent as usize].name.clone(),
                child: child.name.clone(),
                first_ns,
                last_ns,
                after_last: matches!(how, LinkMiss::After),
            }
        };
        // ancestor ← target, then ancestor ← fixed, built child first.
        let mut ancestor_target = Transform3::IDENTITY;
        for &i in chain.up_target.iter() {
            ancestor_target = self
                .link_at(i, t_ns)
                .map_err(|m| miss(i, m))?
                .compose(&ancestor_target);
        }
        if chain.up_fixed.len == 0 {
            // `fixed` is an ancestor of `target` (a robot's map → laser).
            return Ok(ancestor_target);
        }
        let mut ancestor_fixed = Transform3::IDENTITY;
        for &i in chain.up_fixed.iter() {
            ancestor_fixed = self
                .link_at(i, t_ns)
                .map_err(|m| miss(i, m))?
                .compose(&ancestor_fixed);
        }
        Ok(ancestor_fixed.inverse().compose(&ancestor_target))
    }
}

/// The links between two frames, resolved once by [`TfBuffer::resolve`]
/// for many lookups.
#[derive(Clone, Copy)]
pub struct ResolvedChain {
    fixed: FrameIndex,
    target: FrameIndex,
    up_target: Chain,
    up_fixed: Chain,
    shape: u64,
}

impl std::fmt::Debug for ResolvedChain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ResolvedChain")
            .field("fixed", &self.fixed)
            .field("target", &self.target)
            .field("up_target", &&self.up_target.frames[..self.up_target.len])
            .field("up_fixed", &&self.up_fixed.frames[..self.up_fixed.len])
            .field("shape", &self.shape)
            .finish()
    }
}

/// Frames of a parent chain, on the stack (a lookup allocates nothing).
#[derive(Clone, Copy)]
struct Chain {
    frames: [FrameIndex; MAX_DEPTH],
    len: usize,
}

impl Default for Chain {
    fn default() -> Self {
        Chain {
            frames: [0; MAX_DEPTH],
            len: 0,
        }
    }
}

impl Chain {
    /// `false` when full (a loop, or a tree deeper than [`MAX_DEPTH`]).
    fn push(&mut self, f: FrameIndex) -> bool {
        if self.len == MAX_DEPTH {
            return false;
        }
        self.frames[self.len] = f;
        self.len += 1;
        true
    }
    fn position(&self, f: FrameIndex) -> Option<usize> {
        self.iter().position(|&g| g == f)
    }
    fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }
    fn iter(&self) -> std::slice::Iter<'_, FrameIndex> {
        self.frames[..self.len].iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn close(a: Pose2, b: Pose2) -> bool {
        let dth = (a.theta - b.theta + PI).rem_euclid(2.0 * PI) - PI;
        (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9 && dth.abs() < 1e-9
    }

    fn compose2(a: Pose2, b: Pose2) -> Pose2 {
        let (s, c) = a.theta.sin_cos();
        Pose2::new(
            a.x + c * b.x - s * b.y,
            a.y + s * b.x + c * b.y,
            a.theta + b.theta,
        )
    }

    fn planar(p: Pose2) -> Transform3 {
        Transform3::planar(p.x, p.y, p.theta)
    }

    #[test]
    fn one_link_is_interpolated_linearly_and_by_the_shortest_angle() {
        let mut tf = TfBuffer::new();
        tf.set_dynamic("map", "laser", 1_000, Transform3::planar(0.0, 0.0, 3.0));
        tf.set_dynamic("map", "laser", 2_000, Transform3::planar(2.0, -4.0, -3.0));
        let p = tf.lookup("map", "laser", 1_500).unwrap();
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y + 2.0).abs() < 1e-12);
        assert!((p.theta.abs() - PI).abs() < 1e-9, "{}", p.theta);
        let p = tf.lookup("map", "laser", 1_250).unwrap();
        let want = 3.0 + 0.25 * (2.0 * PI - 6.0);
        assert!(close(p, Pose2::new(0.5, -1.0, want)), "{p:?}");
        // At a sample: that sample.
        assert!(close(
            tf.lookup("map", "laser", 2_000).unwrap(),
            Pose2::new(2.0, -4.0, -3.0)
        ));
    }

    #[test]
    fn chains_of_one_to_four_links_compose_either_way() {
        let links = [
            ("map", "odom", Pose2::new(1.0, 2.0, 0.3)),
            ("odom", "base_link", Pose2::new(-0.5, 4.0, -1.2)),
            ("base_link", "laser", Pose2::new(0.2, 0.0, PI)),
            ("laser", "optical", Pose2::new(0.0, 0.1, 0.5)),
        ];
        for n in 1..=4 {
            let mut tf = TfBuffer::new();
            let mut want = Pose2::new(0.0, 0.0, 0.0);
            for (i, (p, c, pose)) in links[..n].iter().enumerate() {
                if i % 2 == 0 {
                    tf.set_static(p, c, planar(*pose));
                } else {
                    tf.set_dynamic(p, c, 10, planar(*pose));
                    tf.set_dynamic(p, c, 20, planar(*pose));
                }
                want = compose2(want, *pose);
            }
            let leaf = links[n - 1].1;
            let got = tf.lookup("map", leaf, 15).unwrap();
            assert!(close(got, want), "{n} links: {got:?} vs {want:?}");
            // The other way round is the inverse.
            let back = tf.lookup(leaf, "map", 15).unwrap();
            assert!(close(compose2(want, back), Pose2::new(0.0, 0.0, 0.0)));
        }
    }

    #[test]
    fn siblings_meet_at_their_common_ancestor() {
        let mut tf = TfBuffer::new();
        tf.set_static("base_link", "laser", Transform3::planar(1.0, 0.0, 0.0));
        tf.set_static(
            "base_link",
            "camera",
            Transform3::planar(0.0, 1.0, PI / 2.0),
        );
        // camera ← laser: the laser at (1, 0) of base is (-1, -1)... in camera axes.
        let p = tf.lookup("camera", "laser", 0).unwrap();
        assert!(close(p, Pose2::new(-1.0, -1.0, -PI / 2.0)), "{p:?}");
    }

    #[test]
    fn a_tilted_static_mount_composes_in_3d() {
        // An upside-down laser (roll π, 0.3 m up) under a base turned a
        // quarter left: its offset turns with the base, its x axis stays the
        // base's.
        let mut tf = TfBuffer::new();
        tf.set_dynamic(
            "odom",
            "base_link",
            0,
            Transform3::planar(1.0, 1.0, PI / 2.0),
        );
        let flipped = Transform3 {
            translation: [0.5, 0.0, 0.3],
            rotation: [1.0, 0.0, 0.0, 0.0],
        };
        tf.set_static("base_link", "laser", flipped);
        let t = tf.lookup_transform("odom", "laser", 0).unwrap();
        assert!((t.translation[0] - 1.0).abs() < 1e-12);
        assert!((t.translation[1] - 1.5).abs() < 1e-12);
        assert!((t.translation[2] - 0.3).abs() < 1e-12);
        // A point 1 m along the laser's x lands 1 m along the base's x.
        let p = rotate(t.rotation, [1.0, 0.0, 0.0]);
        assert!(p[0].abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn extrapolation_is_refused_beyond_the_tolerance_naming_the_link() {
        let mut tf = TfBuffer::new();
        tf.set_dynamic("map", "odom", 1_000_000_000, Transform3::IDENTITY);
        tf.set_dynamic("map", "odom", 11_900_000_000, Transform3::IDENTITY);
        tf.set_dynamic("odom", "base_link", 0, Transform3::IDENTITY);
        tf.set_dynamic("odom", "base_link", 20_000_000_000, Transform3::IDENTITY);
        tf.set_static("base_link", "laser", Transform3::IDENTITY);
        let e = tf.lookup("map", "laser", 12_300_000_000).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no transform from `map` to `laser` at t = 12.300 s: `map → odom` ends at 11.900 s"
        );
        assert!(matches!(
            e,
            TfError::Extrapolation {
                after_last: true,
                ..
            }
        ));
        let e = tf.lookup("map", "laser", 500_000_000).unwrap_err();
        assert!(
            e.to_string().ends_with("`map → odom` starts at 1.000 s"),
            "{e}"
        );
        assert!(matches!(
            e,
            TfError::Extrapolation {
                after_last: false,
                ..
            }
        ));
        // Within the tolerance the end sample holds.
        tf.max_extrapolation_ns = 400_000_000;
        assert!(tf.lookup("map", "laser", 12_300_000_000).is_ok());
        assert!(tf.lookup("map", "laser", 12_300_000_001).is_err());
        assert!(tf.lookup("map", "laser", 600_000_000).is_ok());
        assert!(tf.lookup("map", "laser", 599_999_999).is_err());
    }

    #[test]
    fn a_single_sample_holds_only_at_its_stamp() {
        let mut tf = TfBuffer::new();
        tf.set_dynamic("map", "laser", 100, Transform3::planar(1.0, 0.0, 0.0));
        assert!(tf.lookup("map", "laser", 100).is_ok());
        assert!(tf.lookup("map", "laser", 101).is_err());
    }

    #[test]
    fn static_links_hold_at_any_time() {
        let mut tf = TfBuffer::new();
        tf.set_static("base_link", "laser", Transform3::planar(0.1, 0.0, 0.0));
        assert!(tf.lookup("base_link", "laser", 0).is_ok());
        assert!(tf.lookup("base_link", "laser", u64::MAX).is_ok());
    }

    #[test]
    fn unknown_disconnected_and_looping_frames_are_clear_errors() {
        let mut tf = TfBuffer::new();
        tf.set_static("map", "odom", Transform3::IDENTITY);
        tf.set_static("base_link", "laser", Transform3::IDENTITY);
        assert_eq!(
            tf.lookup("map", "laser", 0).unwrap_err().to_string(),
            "`laser` is not connected to `map`"
        );
        assert_eq!(
            tf.lookup("map", "camera", 0).unwrap_err().to_string(),
            "no transform names frame `camera`"
        );
        tf.set_static("laser", "base_link", Transform3::IDENTITY);
        assert!(matches!(
            tf.lookup("map", "laser", 0),
            Err(TfError::Loop { .. })
        ));
        // A frame to itself is the identity, known or not.
        assert_eq!(
            tf.lookup("nowhere", "nowhere", 0),
            Ok(Pose2::new(0.0, 0.0, 0.0))
        );
    }

    #[test]
    fn out_of_order_and_repeated_samples_are_sorted() {
        let mut tf = TfBuffer::new();
        tf.set_dynamic("map", "laser", 30, Transform3::planar(3.0, 0.0, 0.0));
        tf.set_dynamic("map", "laser", 10, Transform3::planar(1.0, 0.0, 0.0));
        tf.set_dynamic("map", "laser", 20, Transform3::planar(9.0, 0.0, 0.0));
        tf.set_dynamic("map", "laser", 20, Transform3::planar(2.0, 0.0, 0.0));
        assert_eq!(tf.samples(), 3);
        assert!((tf.lookup("map", "laser", 25).unwrap().x - 2.5).abs() < 1e-12);
        assert!((tf.lookup("map", "laser", 15).unwrap().x - 1.5).abs() < 1e-12);
    }

    #[test]
    fn forgetting_keeps_the_sample_before_the_horizon() {
        let mut tf = TfBuffer::new();
        for t in 0..10u64 {
            tf.set_dynamic(
                "map",
                "laser",
                t * 10,
                Transform3::planar(t as f64, 0.0, 0.0),
            );
        }
        tf.forget_before(45);
        assert_eq!(tf.samples(), 6); // 40, 50, ..., 90
        assert!((tf.lookup("map", "laser", 45).unwrap().x - 4.5).abs() < 1e-12);
        assert!(tf.lookup("map", "laser", 35).is_err());
        assert_eq!(tf.chain_end_ns("map", "laser"), Some(90));
    }

    #[test]
    fn a_resolved_chain_looks_up_as_the_named_lookup_until_the_shape_changes() {
        let mut tf = TfBuffer::new();
        tf.set_static("base_link", "laser", Transform3::planar(0.3, 0.1, 0.2));
        for k in 0..20u64 {
            let s = k as f64;
            tf.set_dynamic(
                "odom",
                "base_link",
                k * 100,
                Transform3::planar(s, 0.5 * s, 0.1 * s),
            );
            if k % 5 == 0 {
                tf.set_dynamic(
                    "map",
                    "odom",
                    k * 100,
                    Transform3::planar(0.01 * s, 0.0, 0.02 * s),
                );
            }
        }
        let chain = tf.resolve("map", "laser").unwrap();
        assert!(tf.is_current(&chain));
        for t in [0, 50, 333, 1500, 1501, 1900] {
            assert_eq!(
                tf.lookup_resolved(&chain, t),
                tf.lookup("map", "laser", t),
                "t = {t}"
            );
        }
        // The same errors, too.
        assert_eq!(
            tf.lookup_resolved(&chain, 1950),
            tf.lookup("map", "laser", 1950)
        );
        assert!(tf.lookup_resolved(&chain, 1950).is_err());
        assert_eq!(tf.resolved_chain_end(&chain), tf.chain_end("map", "laser"));
        assert_eq!(tf.resolved_chain_end(&chain), Some((1500, "odom")));
        // A sample keeps the shape; a new frame or link does not.
        tf.set_dynamic("map", "odom", 2000, Transform3::IDENTITY);
        assert!(tf.is_current(&chain));
        tf.set_static("laser", "laser_optical", Transform3::IDENTITY);
        assert!(!tf.is_current(&chain));
        assert!(matches!(
            tf.resolve("map", "nowhere"),
            Err(TfError::UnknownFrame { .. })
        ));
        // Siblings: the fixed frame is not an ancestor.
        tf.set_static("base_link", "imu", Transform3::planar(-0.1, 0.0, 1.0));
        let sib = tf.resolve("imu", "laser").unwrap();
        assert_eq!(
            tf.lookup_resolved(&sib, 700),
            tf.lookup("imu", "laser", 700)
        );
        assert!(tf.lookup_resolved(&sib, 700).is_ok());
    }

    #[test]
    fn a_new_parent_replaces_the_link() {
        let mut tf = TfBuffer::new();
        tf.set_static("odom", "base_link", Transform3::IDENTITY);
        tf.set_dynamic("map", "base_link", 5, Transform3::planar(1.0, 0.0, 0.0));
        assert_eq!(tf.links(), 1);
        assert!(tf.lookup("odom", "base_link", 5).is_err());
        assert!((tf.lookup("map", "base_link", 5).unwrap().x - 1.0).abs() < 1e-12);
    }
}
