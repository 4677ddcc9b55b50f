//! The registered contact laws: [`Law`], the enum the run layer holds, with one line per law at
//! the bottom of this file (its `contact.law` name, variant and type). A law is one file in
//! `src/model/` with its type, an `impl ContactLaw` and an `impl FromConstants`; registering it
//! here makes it a `contact.law` value, and the engine runs its loops monomorphised for it
//! ([`ContactLaw::visit`]).

use crate::model::contact::Collision;
use crate::model::law::{ContactForce, ContactLaw, LawVisitor};

/// The scene's `[contact]` constants, as given (units are the law's: see its type).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constants {
    /// `contact.k_n`: normal stiffness.
    pub k_n: f64,
    /// `contact.k_s`: tangential stiffness.
    pub k_s: f64,
    /// `contact.gamma_n`: normal damping.
    pub gamma_n: f64,
    /// `contact.mu`: Coulomb friction coefficient.
    pub mu: f64,
    /// `contact.shear_truncation`.
    pub shear_truncation: bool,
    /// `contact.onset_correction` (a law without the variant refuses it: `FromConstants`).
    pub onset_correction: bool,
}

/// A law built from the scene's constants.
pub trait FromConstants: Sized {
    /// Units of `contact.k_n` (and `k_s`) and of `contact.gamma_n` under the law, as printed.
    const UNITS: (&'static str, &'static str);

    /// The law with constants `c`, or why `c` does not fit it: (the key, the reason).
    fn from_constants(c: &Constants) -> Result<Self, (&'static str, String)>;
}

macro_rules! laws {
    ($($name:literal => $variant:ident($ty:ty),)+) => {
        /// One of the registered contact laws (`contact.law`).
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub enum Law {
            $(
                #[doc = concat!("`contact.law = \"", $name, "\"`.")]
                $variant($ty),
            )+
        }

        impl Law {
            /// The values `contact.law` accepts.
            pub const NAMES: &'static [&'static str] = &[$($name),+];

            /// The law called `name` with the constants `c`: `Ok(None)` for an unknown name.
            pub fn named(
                name: &str,
                c: &Constants,
            ) -> Result<Option<Law>, (&'static str, String)> {
                Ok(match name {
                    $($name => Some(Law::$variant(<$ty as FromConstants>::from_constants(c)?)),)+
                    _ => None,
                })
            }

            /// Units of the stiffnesses and of the damping under the law
            /// ([`FromConstants::UNITS`]).
            pub fn units(&self) -> (&'static str, &'static str) {
                match self {
                    $(Law::$variant(_) => <$ty as FromConstants>::UNITS,)+
                }
            }

            /// The law's `contact.law` name.
            pub fn name(&self) -> &'static str {
                match self {
                    $(Law::$variant(_) => $name,)+
                }
            }
        }

        $(
            impl From<$ty> for Law {
                fn from(l: $ty) -> Law {
                    Law::$variant(l)
                }
            }
        )+

        /// Each call is the held law's; the engine's loops do not call these per contact but
        /// resolve the law once ([`ContactLaw::visit`]).
        impl ContactLaw for Law {
            fn onset_correction(&self) -> bool {
                match self {
                    $(Law::$variant(l) => ContactLaw::onset_correction(l),)+
                }
            }

            fn has_friction(&self) -> bool {
                match self {
                    $(Law::$variant(l) => ContactLaw::has_friction(l),)+
                }
            }

            fn damp(&self, dt: f64) -> f64 {
                match self {
                    $(Law::$variant(l) => ContactLaw::damp(l, dt),)+
                }
            }

            fn normal_force_step<const ONSET: bool>(
                &self,
                overlap: f64,
                r_e: f64,
                d_n: f64,
                m_e: f64,
                damp: f64,
            ) -> f64 {
                match self {
                    $(Law::$variant(l) => ContactLaw::normal_force_step::<ONSET>(l, overlap, r_e, d_n, m_e, damp),)+
                }
            }

            fn force_step<const ONSET: bool>(
                &self,
                overlap: f64,
                r_e: f64,
                d_n: f64,
                d_s: f64,
                m_e: f64,
                shear: f64,
                damp: f64,
            ) -> ContactForce {
                match self {
                    $(Law::$variant(l) => ContactLaw::force_step::<ONSET>(l, overlap, r_e, d_n, d_s, m_e, shear, damp),)+
                }
            }

            fn force(
                &self,
                overlap: f64,
                r_e: f64,
                v_n: f64,
                slip: f64,
                m_e: f64,
                shear: f64,
                dt: f64,
            ) -> ContactForce {
                match self {
                    $(Law::$variant(l) => ContactLaw::force(l, overlap, r_e, v_n, slip, m_e, shear, dt),)+
                }
            }

            fn normal_energy(&self, overlap: f64, r_e: f64) -> f64 {
                match self {
                    $(Law::$variant(l) => ContactLaw::normal_energy(l, overlap, r_e),)+
                }
            }

            fn shear_energy(&self, overlap: f64, r_e: f64, shear: f64) -> f64 {
                match self {
                    $(Law::$variant(l) => ContactLaw::shear_energy(l, overlap, r_e, shear),)+
                }
            }

            fn elastic_energy(&self, overlap: f64, r_e: f64, shear: f64) -> (f64, f64) {
                match self {
                    $(Law::$variant(l) => ContactLaw::elastic_energy(l, overlap, r_e, shear),)+
                }
            }

            fn dissipation(
                &self,
                overlap: f64,
                r_e: f64,
                m_e: f64,
                v_n: f64,
                slip: f64,
                f_s: f64,
                shear_old: f64,
                shear_new: f64,
                dt: f64,
            ) -> (f64, f64) {
                match self {
                    $(Law::$variant(l) => ContactLaw::dissipation(l, overlap, r_e, m_e, v_n, slip, f_s, shear_old, shear_new, dt),)+
                }
            }

            fn collision(&self, m_e: f64) -> Option<Collision> {
                match self {
                    $(Law::$variant(l) => ContactLaw::collision(l, m_e),)+
                }
            }

            fn impact(&self, m_e: f64, r_e: f64, v: f64) -> Collision {
                match self {
                    $(Law::$variant(l) => ContactLaw::impact(l, m_e, r_e, v),)+
                }
            }

            fn stability_time(&self, m_e: f64, r_e: f64, v: f64) -> f64 {
                match self {
                    $(Law::$variant(l) => ContactLaw::stability_time(l, m_e, r_e, v),)+
                }
            }

            fn same_law(&self, other: &Law) -> bool {
                std::mem::discriminant(self) == std::mem::discriminant(other)
            }

            #[inline(always)]
            fn visit<V: LawVisitor>(&self, wall: &Law, v: V) -> V::Output {
                match (self, wall) {
                    $((Law::$variant(l), Law::$variant(w)) => v.visit(l, w),)+
                    // A scene builds both from one `contact.law` ([`Law::named`]).
                    #[allow(unreachable_patterns)]
                    _ => unreachable!("the plates' law is the particles' law with other constants"),
                }
            }
        }
    };
}

// The registered laws: one line each.
laws! {
    "cundall-strack" => CundallStrack(crate::model::contact::CundallStrack),
    "hertz-mindlin" => HertzMindlin(crate::model::hertz::HertzMindlin),
}
