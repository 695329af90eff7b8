//! The registry of row modules: the one list a new [`Module`] is added to. The CLI, `nlls
//! plan`, `nlls bench jacobians` and the Python package find a module here by its name.
//!
//! ```
//! use nlls_problems::module::Module;
//! use nlls_problems::modules::{self, Visitor};
//! struct Columns;
//! impl Visitor for Columns {
//!     type Output = &'static [&'static str];
//!     fn visit<M: Module>(self) -> Self::Output {
//!         M::FILE_COLUMNS
//!     }
//! }
//! assert_eq!(modules::visit("sphere", Columns), Some(&["x", "y", "z"][..]));
//! assert!(modules::NAMES.contains(&"hand-eye"));
//! assert_eq!(modules::visit("no-such-module", Columns), None);
//! ```

use crate::module::Module;

/// Code run with one module's type: what [`visit`] calls.
pub trait Visitor {
    /// What the visit returns.
    type Output;
    /// The visit, with the module `M`.
    fn visit<M: Module>(self) -> Self::Output;
}

/// The registry: each module's type, once.
macro_rules! registry {
    ($($module:ty),* $(,)?) => {
        /// The names of the registered modules, in the order of the registry.
        pub const NAMES: &[&str] = &[$(<$module as Module>::NAME),*];

        /// The one-line description of each registered module, in the order of [`NAMES`].
        pub const ABOUT: &[&str] = &[$(<$module as Module>::ABOUT),*];

        /// Calls `visitor` with the module named `name`, or `None` when none has that name.
        pub fn visit<V: Visitor>(name: &str, visitor: V) -> Option<V::Output> {
            $(
                if name == <$module as Module>::NAME {
                    return Some(visitor.visit::<$module>());
                }
            )*
            None
        }
    };
}

registry![
    crate::registration::Registration,
    crate::hand_eye::HandEye,
    crate::plane::Plane,
    crate::sphere::Sphere,
    crate::pivot::Pivot,
];

/// The modules that accept the `nlls fit` option `option` (`marker`), in the registry's order.
pub fn accepting(option: &str) -> Vec<&'static str> {
    struct Accepts<'a>(&'a str);
    impl Visitor for Accepts<'_> {
        type Output = bool;
        fn visit<M: Module>(self) -> bool {
            M::OPTIONS.contains(&self.0)
        }
    }
    NAMES
        .iter()
        .copied()
        .filter(|name| visit(name, Accepts(option)) == Some(true))
        .collect()
}
