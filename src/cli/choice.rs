//! The library's enums as clap values: names, help and hidden values from their strum derives,
//! so that clap stays in this crate (docs/design.md#crates).

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

/// A value parser for `T`: one possible value per variant, named as `T` parses and prints it,
/// its doc comment as help, hidden where the variant has the `hidden` property.
pub fn choice<T>() -> impl TypedValueParser<Value = T>
where
    T: strum::VariantArray
        + strum::EnumMessage
        + strum::EnumProperty
        + std::str::FromStr
        + Copy
        + Send
        + Sync
        + 'static,
    &'static str: From<T>,
{
    let values = T::VARIANTS.iter().map(|&v| {
        let value =
            PossibleValue::new(<&'static str>::from(v)).hide(v.get_bool("hidden").unwrap_or(false));
        match v.get_documentation() {
            Some(doc) => value.help(doc),
            None => value,
        }
    });
    PossibleValuesParser::new(values).map(|name| {
        T::VARIANTS
            .iter()
            .copied()
            .find(|&v| <&'static str>::from(v) == name)
            .unwrap_or(T::VARIANTS[0])
    })
}
