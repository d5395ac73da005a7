//! Field-wise helpers for plain structs of counters.

/// Implements `fn $name(&mut self, other: &Self)` on `$ty`, adding each
/// listed field of `other` to `self`'s (the fields not listed are left as
/// they are), for totals over runs.
macro_rules! add_fields {
    ($(#[$attr:meta])* $vis:vis fn $name:ident for $ty:ty { $($field:ident),* $(,)? }) => {
        impl $ty {
            $(#[$attr])*
            $vis fn $name(&mut self, other: &$ty) {
                $(self.$field += other.$field;)*
            }
        }
    };
}

pub(crate) use add_fields;
