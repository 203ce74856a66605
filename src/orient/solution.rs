//! The solution of a network orientation: poses and points with covariance, the model
//! test, residuals with their standardised values, rejected observations.

use super::adjust::{angle_terms, bar_terms, tilt_terms, Gauge, Iterated, Row, Solver, St, Used};
use super::problem::Net;
use super::OrientError;
use crate::frames::{Point, Pose, Rotation, H, T};
use crate::par::*;
use crate::quality::ModelTest;
use crate::termination::Termination;
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector3};

/// One transmitter of the solution.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct TransmitterSolution {
    /// Its id.
    pub id: String,
    /// `p_T = R_HT p_H + t_HT`.
    pub pose: Pose<H, T>,
    /// 6×6 covariance of `(δ, ε)`: `R ← exp([δ]×) R` (δ in T), `t ← t + ε` (a-priori,
    /// under the declared noise; zero rows for what the datum holds).
    pub covariance: Matrix6<f64>,
}

impl TransmitterSolution {
    /// The transmitter's centre in H, `c = −R_HTᵀ t_HT`.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.pose.rotation.matrix().transpose() * self.pose.translation)
    }

    /// The 3×3 covariance of [`centre`](Self::centre): `δc = −Rᵀ ε − Rᵀ [t]× δ`.
    pub fn centre_covariance(&self) -> Matrix3<f64> {
        let rt = self.pose.rotation.matrix().transpose();
        let j_d = -(rt * crate::frames::skew(&self.pose.translation));
        let mut j = nalgebra::Matrix3x6::<f64>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&j_d);
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rt));
        j * self.covariance * j.transpose()
    }

    /// 1σ of the heading (the rotation about the vertical z_H), radians:
    /// `√(u_Tᵀ Σ_δ u_T)`, `u_T = R_HT e_z` (a rotation φ about z_H is `δ = φ u_T`).
    pub fn heading_sigma(&self) -> f64 {
        let u: Vector3<f64> = self.pose.rotation.matrix().column(2).into();
        let s = self.covariance.fixed_view::<3, 3>(0, 0);
        (u.dot(&(s * u))).max(0.0).sqrt()
    }
}

/// One point of the solution.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct PointSolution {
    /// Its id.
    pub id: String,
    /// Its position in H.
    pub position: Point<H>,
    /// Its 3×3 covariance, m² (a-priori).
    pub covariance: Matrix3<f64>,
}

/// One probe of the solution: its pose `p_H = R_HP o + t_HP` (its receivers' points,
/// with their covariance from it, are in [`NetworkSolution::points`]).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ProbeSolution {
    /// The ids of its receivers' points.
    pub points: Vec<String>,
    /// `R_HP` (probe frame P → H).
    pub rotation: Matrix3<f64>,
    /// `t_HP`, metres.
    pub translation: Vector3<f64>,
    /// 6×6 covariance of `(δ, ε)`: `R_HP ← exp([δ]×) R_HP` (δ in H), `t_HP ← t_HP + ε`.
    pub covariance: Matrix6<f64>,
}

/// What an observation is.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum ObservationKind {
    /// A scan angle (fan 0-based).
    ScanAngle {
        /// The point's id.
        point: String,
        /// The transmitter's id.
        transmitter: String,
        /// The fan, 0-based.
        fan: usize,
    },
    /// A scale-bar length (index in [`NetworkProblem::scale_bars`](super::NetworkProblem)).
    ScaleBar {
        /// Index of the bar.
        index: usize,
    },
    /// One axis of a control point.
    Control {
        /// The point's id.
        point: String,
        /// The axis (0 = x, 1 = y, 2 = z).
        axis: usize,
    },
    /// One whitened component of a tilt reading (0 or 1: the two directions orthogonal
    /// to `u_S`, decorrelated).
    Tilt {
        /// The transmitter's id.
        transmitter: String,
        /// The component.
        component: usize,
    },
    /// A whole tilt reading (both components, tested as a block with 2 degrees of
    /// freedom): how data snooping names a rejected reading.
    TiltReading {
        /// The transmitter's id.
        transmitter: String,
    },
}

impl std::fmt::Display for ObservationKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::ScanAngle {
                point,
                transmitter,
                fan,
            } => write!(
                f,
                "scan angle of point {point}, transmitter {transmitter}, fan {}",
                fan + 1
            ),
            Self::ScaleBar { index } => write!(f, "scale bar {}", index + 1),
            Self::Control { point, axis } => {
                write!(
                    f,
                    "control point {point}, axis {}",
                    ["x", "y", "z"][*axis % 3]
                )
            }
            Self::Tilt {
                transmitter,
                component,
            } => write!(
                f,
                "tilt reading of transmitter {transmitter}, component {}",
                component + 1
            ),
            Self::TiltReading { transmitter } => {
                write!(f, "tilt reading of transmitter {transmitter}")
            }
        }
    }
}

/// The residual of one observation at the solution.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Residual {
    /// The observation.
    pub kind: ObservationKind,
    /// `model − observed`: radians (scan angle, wrapped to (−π, π]), metres (bar,
    /// control); for a tilt component the whitened value (dimensionless).
    pub value: f64,
    /// `value / σ` (the whitened residual).
    pub normalised: f64,
    /// Baarda's standardised residual `w = normalised / √r_i` (standard normal when
    /// the observation is sound); NaN where `r_i ≈ 0` (an uncontrolled observation).
    pub w: f64,
    /// The redundancy number `r_i = 1 − (J N⁻¹ Jᵀ)_ii` (whitened).
    pub redundancy_number: f64,
    /// Whether it took part in the final adjustment (false: rejected).
    pub used: bool,
}

/// An observation removed by data snooping (any kind: scan angle, scale bar, control
/// coordinate, tilt reading).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RejectedObservation {
    /// What was removed ([`ObservationKind::TiltReading`] for a tilt reading).
    pub kind: ObservationKind,
    /// The point's id (a scan angle or a control coordinate; empty otherwise).
    pub point: String,
    /// The transmitter's id (a scan angle or a tilt reading; empty otherwise).
    pub transmitter: String,
    /// The fan, 0-based (a scan angle; 0 otherwise).
    pub fan: usize,
    /// Its standardised residual when it was removed: `w = v / σ_v` for a scalar
    /// observation; for a tilt reading `√T`, `T = vᵀ Q_v⁻¹ v` its 2-dof statistic.
    pub w: f64,
    /// Its residual at the final solution (which it no longer takes part in),
    /// `model − observed` (minus the estimated gross error): radians for a scan angle,
    /// metres for a bar or a control coordinate; for a tilt reading the angle
    /// `‖R_TS R_HT e_z − u_S‖`, radians.
    pub value: f64,
}

/// An observation data snooping found suspect but did not remove, and why (its removal
/// would leave the datum deficient, a point undetermined, or the normal matrix
/// singular). The model test then still fails: the solution is not to be trusted.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct KeptSuspect {
    /// The observation.
    pub kind: ObservationKind,
    /// Its standardised residual (as [`RejectedObservation::w`]).
    pub w: f64,
    /// Why it was kept.
    pub reason: String,
}

/// The result of [`orient`](super::orient).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct NetworkSolution {
    /// The transmitters, in the problem's order.
    pub transmitters: Vec<TransmitterSolution>,
    /// The points, in the problem's order (a probe's receivers included).
    pub points: Vec<PointSolution>,
    /// The probes, in the problem's order.
    pub probes: Vec<ProbeSolution>,
    /// The full `6M × 6M` covariance of the poses (transmitter-major, `(δ, ε)` each),
    /// when [`OrientOptions::full_covariance`](super::OrientOptions) asked for it.
    pub pose_covariance: Option<DMatrix<f64>>,
    /// The global model test: `Ω` the weighted residual sum, redundancy
    /// `n − u + d` (observations, unknowns, datum defects), `χ²`, pass/fail.
    pub fit: ModelTest,
    /// Every observation's residual (rejected ones included, `used: false`).
    pub residuals: Vec<Residual>,
    /// Observations removed as gross errors, in the order removed.
    pub rejected: Vec<RejectedObservation>,
    /// Observations found suspect but kept (their removal would leave the network
    /// undetermined), with the reason.
    pub kept_suspects: Vec<KeptSuspect>,
    /// Iterations of the last adjustment (summed over the re-adjustments).
    pub iterations: usize,
    /// How the last adjustment ended.
    pub termination: Termination,
    /// How the datum was imposed (in words, for the report).
    pub datum: String,
}

/// The covariance and residuals at a solved state.
pub(crate) struct Evaluated {
    pub transmitters: Vec<TransmitterSolution>,
    pub points: Vec<PointSolution>,
    pub probes: Vec<ProbeSolution>,
    pub pose_covariance: DMatrix<f64>,
    pub fit: ModelTest,
    pub residuals: Vec<Residual>,
    /// For each scan angle: its index in `residuals`.
    pub angle_residual: Vec<usize>,
    /// For each scale bar: its index in `residuals`.
    pub bar_residual: Vec<usize>,
    /// For each controlled axis: its index in `residuals`.
    pub ctrl_residual: Vec<usize>,
    /// Per transmitter with a tilt reading: the 2-dof statistic `T = vᵀ Q_v⁻¹ v`
    /// (whitened) and the misfit `‖R_TS R e_z − u_S‖` (rad); NaN without a reading.
    pub tilt_test: Vec<(f64, f64)>,
}

/// Covariance, residuals, standardised residuals and the model test at `it.st`.
pub(crate) fn evaluate(
    net: &Net<'_>,
    it: &Iterated,
    used: &Used,
    significance: f64,
    sv: &Solver,
) -> Result<Evaluated, OrientError> {
    let st: &St = &it.st;
    let m = net.models.len();
    let lin = super::adjust::linearize(net, st, used).ok_or_else(|| OrientError::Singular {
        reason: "a scan angle cannot be evaluated at the solution".into(),
    })?;
    let gauge = Gauge::new(net, st);
    let Some((_, Some(sc), red_groups)) = sv.solve(&lin, st, &gauge, 0.0, true) else {
        // Which part failed: a group (point) or the poses' system?
        let bad = lin
            .groups
            .iter()
            .position(|g| g.u.clone().cholesky().is_none())
            .map(|g| net.pt_ids[net.groups[g].points[0]].to_string());
        let points_fail = super::adjust::reduce_groups(&lin, 0.0).is_none();
        return Err(match (points_fail, bad) {
            (true, bad) | (false, bad @ Some(_)) => OrientError::PointUndetermined {
                point: bad.unwrap_or_default(),
                reason: "its normal matrix is singular at the solution".into(),
            },
            (false, None) => OrientError::Datum {
                reason: "the normal matrix of the poses is singular: the datum (control \
                     points, scale bars, tilt sensors) does not fix the network"
                    .into(),
            },
        });
    };
    // Per group: Σ_pp and Z_j = Σ_k Σc[j,k] Y_k.
    let mut points = Vec::with_capacity(st.p.len());
    let mut pcov = vec![Matrix3::zeros(); st.p.len()];
    let mut residuals = Vec::new();
    let mut angle_residual = vec![usize::MAX; net.angles.len()];
    let mut bar_residual = vec![usize::MAX; net.bars.len()];
    let mut ctrl_residual = vec![usize::MAX; net.ctrl.len()];
    let mut tilt_test = vec![(f64::NAN, f64::NAN); m];
    let mut omega = 0.0;
    let mut n_obs = 0usize;
    // Per group, in parallel: the points' covariances, the residuals (angles tagged
    // with their index), Ω and the count of its observations.
    type GroupOut = (
        Vec<(usize, Matrix3<f64>)>,
        Vec<(usize, Matrix6<f64>)>,
        Vec<(Tag, Residual)>,
        f64,
        usize,
    );
    let per_group = |((g, gl), gr): (
        (&super::problem::Group, &super::adjust::GroupLin),
        &super::adjust::GroupRed,
    )|
     -> GroupOut {
        let mut pcov_g = Vec::with_capacity(g.points.len());
        let mut res_g: Vec<(Tag, Residual)> =
            Vec::with_capacity(g.angles.len() + g.bars.len() + g.ctrl.len());
        let mut omega = 0.0;
        let mut n_obs = 0usize;
        // Σc of the group's transmitters, Z = Σc Y (6T × 3n), Σ_pp = U⁻¹ + Yᵀ Z.
        let nt = gl.txs.len();
        let mut csub = DMatrix::<f64>::zeros(6 * nt, 6 * nt);
        for (qa, &ja) in gl.txs.iter().enumerate() {
            for (qb, &jb) in gl.txs.iter().enumerate() {
                csub.fixed_view_mut::<6, 6>(6 * qa, 6 * qb)
                    .copy_from(&sc.fixed_view::<6, 6>(6 * ja, 6 * jb));
            }
        }
        let z = csub * gr.yt.transpose();
        let spp = gr.chol.inverse() + &gr.yt * &z;
        let mut probe_g = Vec::with_capacity(g.probes.len());
        for &k in &g.points {
            let l = net.slot[k].1;
            match net.probe_of[k] {
                None => pcov_g.push((k, spp.fixed_view::<3, 3>(l, l).into())),
                Some(pr) => {
                    // p = R_HP o + t_HP: ∂p/∂(δ, ε) = (−[a]×, I), a = R_HP o.
                    let a = st.p[k] - st.probe[pr].1;
                    let mut jm = nalgebra::Matrix3x6::<f64>::zeros();
                    jm.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&(-crate::frames::skew(&a)));
                    jm.fixed_view_mut::<3, 3>(0, 3)
                        .copy_from(&Matrix3::identity());
                    let c6: Matrix6<f64> = spp.fixed_view::<6, 6>(l, l).into();
                    pcov_g.push((k, jm * c6 * jm.transpose()));
                }
            }
        }
        for &pr in &g.probes {
            let l = net.slot[net.probes[pr].points[0]].1;
            probe_g.push((pr, Matrix6::from(spp.fixed_view::<6, 6>(l, l))));
        }
        // J Σ_pp Jᵀ − 2 j_c Z Jᵀ + j_c Σ_cc j_cᵀ for a row J on the group.
        let zrow = |ti: usize, row: &Row| -> nalgebra::Vector6<f64> {
            let mut v = nalgebra::Vector6::zeros();
            for &(o, len, vals) in &row.ent[..row.n] {
                for r in 0..6 {
                    for i in 0..len {
                        v[r] += z[(6 * ti + r, o + i)] * vals[i];
                    }
                }
            }
            v
        };
        for &i in &g.angles {
            let a = &net.angles[i];
            let (r, jc, jp) = match angle_terms(net, st, a) {
                Some(v) => v,
                None => (f64::NAN, nalgebra::Vector6::zeros(), Vector3::zeros()),
            };
            let mut row = Row::new();
            row.add(net, st, a.pt, &jp);
            let ti = gl.txs.iter().position(|&t| t == a.tx);
            let mut h = row.quad(&spp);
            let cjj = sc.fixed_view::<6, 6>(6 * a.tx, 6 * a.tx);
            h += jc.dot(&(cjj * jc));
            if let Some(ti) = ti {
                h -= 2.0 * jc.dot(&zrow(ti, &row));
            }
            let rn = if used.ang[i] { 1.0 - h } else { 1.0 + h };
            if used.ang[i] {
                omega += r * r;
                n_obs += 1;
            }
            res_g.push((
                Tag::Angle(i),
                Residual {
                    kind: super::ObservationKind::ScanAngle {
                        point: net.pt_ids[a.pt].to_string(),
                        transmitter: net.tx_ids[a.tx].to_string(),
                        fan: a.fan,
                    },
                    value: r * a.sigma,
                    normalised: r,
                    w: standardised(r, rn),
                    redundancy_number: rn,
                    used: used.ang[i],
                },
            ));
        }
        for &i in &g.bars {
            let b = &net.bars[i];
            let (r, e) = bar_terms(st, b).unwrap_or((f64::NAN, Vector3::zeros()));
            let mut row = Row::new();
            row.add(net, st, b.a, &e);
            row.add(net, st, b.b, &(-e));
            let h = row.quad(&spp);
            let rn = if used.bar[i] { 1.0 - h } else { 1.0 + h };
            if used.bar[i] {
                omega += r * r;
                n_obs += 1;
            }
            res_g.push((
                Tag::Bar(i),
                Residual {
                    kind: super::ObservationKind::ScaleBar { index: i },
                    value: r * b.sigma,
                    normalised: r,
                    w: standardised(r, rn),
                    redundancy_number: rn,
                    used: used.bar[i],
                },
            ));
        }
        for &i in &g.ctrl {
            let c = &net.ctrl[i];
            let r = (st.p[c.pt][c.axis] - c.value) / c.sigma;
            let mut row = Row::new();
            row.add(net, st, c.pt, &Vector3::ith(c.axis, 1.0 / c.sigma));
            let h = row.quad(&spp);
            let rn = if used.ctrl[i] { 1.0 - h } else { 1.0 + h };
            if used.ctrl[i] {
                omega += r * r;
                n_obs += 1;
            }
            res_g.push((
                Tag::Ctrl(i),
                Residual {
                    kind: super::ObservationKind::Control {
                        point: net.pt_ids[c.pt].to_string(),
                        axis: c.axis,
                    },
                    value: r * c.sigma,
                    normalised: r,
                    w: standardised(r, rn),
                    redundancy_number: rn,
                    used: used.ctrl[i],
                },
            ));
        }
        (pcov_g, probe_g, res_g, omega, n_obs)
    };
    let outs: Vec<GroupOut> = net
        .groups
        .par_iter()
        .zip(lin.groups.par_iter())
        .zip(red_groups.par_iter())
        .with_min_len(64)
        .map(per_group)
        .collect();
    let mut prcov = vec![Matrix6::zeros(); net.probes.len()];
    for (pc, prc, res, om, n) in outs {
        for (k, c) in pc {
            pcov[k] = c;
        }
        for (i, c) in prc {
            prcov[i] = c;
        }
        for (tag, r) in res {
            match tag {
                Tag::Angle(i) => angle_residual[i] = residuals.len(),
                Tag::Bar(i) => bar_residual[i] = residuals.len(),
                Tag::Ctrl(i) => ctrl_residual[i] = residuals.len(),
            }
            residuals.push(r);
        }
        omega += om;
        n_obs += n;
    }
    for (j, test) in tilt_test.iter_mut().enumerate().take(m) {
        if let Some(tw) = &net.tilt[j] {
            let (r, jt) = tilt_terms(tw, &st.r[j]);
            let cjj = sc.fixed_view::<3, 3>(6 * j, 6 * j);
            let hm = jt * cjj * jt.transpose();
            let on = used.tilt[j];
            // Q_v = I ∓ J Σ Jᵀ (whitened): minus for a used reading, plus for a removed
            // one (its predicted residual's covariance).
            let qv = if on {
                nalgebra::Matrix2::identity() - hm
            } else {
                nalgebra::Matrix2::identity() + hm
            };
            let stat = match qv.try_inverse() {
                Some(qi) if qv.determinant() > 1e-20 => r.dot(&(qi * r)),
                _ => f64::NAN,
            };
            let ut: Vector3<f64> = st.r[j].column(2).into();
            *test = (stat, (tw.r_ts * ut - tw.up).norm());
            for c in 0..2 {
                if on {
                    omega += r[c] * r[c];
                    n_obs += 1;
                }
                let rn = qv[(c, c)];
                residuals.push(Residual {
                    kind: super::ObservationKind::Tilt {
                        transmitter: net.tx_ids[j].to_string(),
                        component: c,
                    },
                    value: r[c],
                    normalised: r[c],
                    w: standardised(r[c], rn),
                    redundancy_number: rn,
                    used: on,
                });
            }
        }
    }
    let unknowns = 6 * m + net.groups.iter().map(|g| g.dim).sum::<usize>() - gauge.defects(m);
    if n_obs < unknowns {
        return Err(OrientError::Datum {
            reason: format!("{n_obs} observations for {unknowns} unknowns"),
        });
    }
    let fit = ModelTest::new(omega, n_obs - unknowns, significance);
    let mut transmitters = Vec::with_capacity(m);
    for j in 0..m {
        let rot: Rotation<H, T> = Rotation::from_matrix_unchecked(st.r[j]);
        transmitters.push(TransmitterSolution {
            id: net.tx_ids[j].to_string(),
            pose: Pose::new(rot, st.t[j]),
            covariance: sc.fixed_view::<6, 6>(6 * j, 6 * j).into(),
        });
    }
    for (k, p) in st.p.iter().enumerate() {
        points.push(PointSolution {
            id: net.pt_ids[k].to_string(),
            position: Point::from_nalgebra(*p),
            covariance: pcov[k],
        });
    }
    let probes = net
        .probes
        .iter()
        .zip(&st.probe)
        .zip(prcov)
        .map(|((pr, (r, t)), c)| ProbeSolution {
            points: pr
                .points
                .iter()
                .map(|&k| net.pt_ids[k].to_string())
                .collect(),
            rotation: *r,
            translation: *t,
            covariance: c,
        })
        .collect();
    Ok(Evaluated {
        transmitters,
        points,
        probes,
        pose_covariance: sc,
        fit,
        residuals,
        angle_residual,
        bar_residual,
        ctrl_residual,
        tilt_test,
    })
}

/// Which observation a group's residual belongs to.
#[derive(Debug, Clone, Copy)]
enum Tag {
    Angle(usize),
    Bar(usize),
    Ctrl(usize),
}

fn standardised(r: f64, rn: f64) -> f64 {
    if rn > 1e-10 {
        r / rn.sqrt()
    } else {
        f64::NAN
    }
}
