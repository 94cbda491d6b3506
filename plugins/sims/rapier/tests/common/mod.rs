//! URDF robots and reference dynamics for the Rapier simulator tests.
#![allow(dead_code)]

use mpcfolio_sim_rapier::{RapierOptions, RapierSimulator};

/// Uniform-rod-like links of a planar chain swinging about y, hanging along −z at q = 0.
#[derive(Clone, Copy, Debug)]
pub struct Rod {
    pub mass: f64,
    /// Joint-to-joint length.
    pub length: f64,
    /// Joint to centre of mass.
    pub com: f64,
    /// Inertia about the centre of mass, about the joint axis.
    pub inertia: f64,
}

impl Rod {
    pub fn uniform(mass: f64, length: f64) -> Rod {
        Rod {
            mass,
            length,
            com: length / 2.0,
            inertia: mass * length * length / 12.0,
        }
    }
}

/// A serial chain `world` → link1 → … with revolute joints `j1…` about y (effort limit 5).
/// `box_foot`: a box collision shape at the end of the last link.
pub fn chain_urdf(rods: &[Rod], box_foot: bool) -> String {
    let mut s = String::from("<robot name=\"chain\">\n  <link name=\"world\"/>\n");
    for (i, rod) in rods.iter().enumerate() {
        let n = i + 1;
        let collision = if box_foot && n == rods.len() {
            format!(
                "<collision><origin xyz=\"0 0 {}\"/><geometry><box size=\"0.1 0.1 0.1\"/></geometry></collision>",
                -rod.length
            )
        } else {
            String::new()
        };
        s += &format!(
            "  <link name=\"link{n}\">\n    <inertial><origin xyz=\"0 0 {}\"/><mass value=\"{}\"/>\
             <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/></inertial>\n    {collision}\n  </link>\n",
            -rod.com,
            rod.mass,
            rod.inertia,
            rod.inertia,
            rod.inertia * 0.01
        );
        let parent = if i == 0 {
            "world".to_string()
        } else {
            format!("link{i}")
        };
        let z = if i == 0 { 0.0 } else { -rods[i - 1].length };
        s += &format!(
            "  <joint name=\"j{n}\" type=\"continuous\"><parent link=\"{parent}\"/><child link=\"link{n}\"/>\
             <origin xyz=\"0 0 {z}\"/><axis xyz=\"0 1 0\"/><limit effort=\"5\" velocity=\"100\"/></joint>\n"
        );
    }
    s + "</robot>\n"
}

pub fn parse(urdf: &str) -> urdf_rs::Robot {
    urdf_rs::read_from_string(urdf).expect("test URDF parses")
}

pub fn chain(rods: &[Rod], options: RapierOptions) -> RapierSimulator {
    RapierSimulator::from_urdf(
        "chain",
        "chain.urdf",
        &parse(&chain_urdf(rods, false)),
        options,
    )
    .expect("chain builds")
}

/// Spong's acrobot (M. W. Spong, "The swing up control problem for the acrobot", IEEE
/// Control Systems 1995): M(q)q̈ + C(q, q̇)q̇ + G(q) = τ, with q1 the angle of link 1 from the
/// horizontal and q2 the angle of link 2 relative to link 1.
#[derive(Clone, Copy, Debug)]
pub struct Spong {
    pub m1: f64,
    pub m2: f64,
    pub l1: f64,
    pub lc1: f64,
    pub lc2: f64,
    pub i1: f64,
    pub i2: f64,
    pub g: f64,
}

impl Spong {
    pub fn new(rod1: Rod, rod2: Rod, g: f64) -> Spong {
        Spong {
            m1: rod1.mass,
            m2: rod2.mass,
            l1: rod1.length,
            lc1: rod1.com,
            lc2: rod2.com,
            i1: rod1.inertia,
            i2: rod2.inertia,
            g,
        }
    }

    /// d/dt (q1, q2, q̇1, q̇2).
    pub fn derivative(&self, s: [f64; 4], tau: [f64; 2]) -> [f64; 4] {
        let Spong {
            m1,
            m2,
            l1,
            lc1,
            lc2,
            i1,
            i2,
            g,
        } = *self;
        let [q1, q2, dq1, dq2] = s;
        let (s2, c2) = q2.sin_cos();
        let d11 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
        let d12 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
        let d22 = m2 * lc2 * lc2 + i2;
        let h1 = -m2 * l1 * lc2 * s2 * dq2 * dq2 - 2.0 * m2 * l1 * lc2 * s2 * dq2 * dq1;
        let h2 = m2 * l1 * lc2 * s2 * dq1 * dq1;
        let phi2 = m2 * lc2 * g * (q1 + q2).cos();
        let phi1 = (m1 * lc1 + m2 * l1) * g * q1.cos() + phi2;
        // [d11 d12; d12 d22] q̈ = τ − h − φ
        let r1 = tau[0] - h1 - phi1;
        let r2 = tau[1] - h2 - phi2;
        let det = d11 * d22 - d12 * d12;
        [
            dq1,
            dq2,
            (d22 * r1 - d12 * r2) / det,
            (d11 * r2 - d12 * r1) / det,
        ]
    }

    pub fn rk4(&self, s: [f64; 4], tau: [f64; 2], h: f64) -> [f64; 4] {
        let add = |a: [f64; 4], k: [f64; 4], f: f64| std::array::from_fn(|i| a[i] + f * k[i]);
        let k1 = self.derivative(s, tau);
        let k2 = self.derivative(add(s, k1, h / 2.0), tau);
        let k3 = self.derivative(add(s, k2, h / 2.0), tau);
        let k4 = self.derivative(add(s, k3, h), tau);
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// Kinetic + potential energy (potential zero at the joint-1 height).
    pub fn energy(&self, s: [f64; 4]) -> f64 {
        let [q1, q2, dq1, dq2] = s;
        let Spong {
            m1,
            m2,
            l1,
            lc1,
            lc2,
            i1,
            i2,
            g,
        } = *self;
        let c2 = q2.cos();
        let d11 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
        let d12 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
        let d22 = m2 * lc2 * lc2 + i2;
        let kinetic = 0.5 * (d11 * dq1 * dq1 + 2.0 * d12 * dq1 * dq2 + d22 * dq2 * dq2);
        let potential = (m1 * lc1 + m2 * l1) * g * q1.sin() + m2 * lc2 * g * (q1 + q2).sin();
        kinetic + potential
    }
}

/// Our joint angles θ (URDF convention: from hanging straight down, right-handed about +y)
/// to Spong's: q1 = θ1 − π/2 (from the horizontal), q2 = θ2 (relative), same velocities.
/// (The URDF chain is Spong's mirrored about the vertical, which leaves the dynamics alone.)
pub fn to_spong(x: &[f64]) -> [f64; 4] {
    [x[0] - std::f64::consts::FRAC_PI_2, x[1], x[2], x[3]]
}

pub fn from_spong(s: [f64; 4]) -> [f64; 4] {
    [s[0] + std::f64::consts::FRAC_PI_2, s[1], s[2], s[3]]
}
