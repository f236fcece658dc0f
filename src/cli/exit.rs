//! The exit code of a failed command: the class of the first error in the chain that has one
//! (docs/design.md#exit-codes). Each crate's error says its own class; this only unwraps them.

use esd_core::ExitClass;

use super::UsageError;

/// The class of `e`: a usage error of the CLI, else that of the first crate error found in its
/// chain (context added on the way keeps it), an I/O error as the environment's, else data.
pub fn class_of(e: &anyhow::Error) -> ExitClass {
    for cause in e.chain() {
        if cause.is::<UsageError>() {
            return ExitClass::Usage;
        }
        macro_rules! crate_errors {
            ($($t:ty),*) => {
                $(if let Some(err) = cause.downcast_ref::<$t>() {
                    return err.exit_class();
                })*
            };
        }
        crate_errors!(
            esd_core::Error,
            esd_recording::Error,
            esd_synth::Error,
            esd_model::Error,
            esd_pipeline::Error,
            esd_report::Error,
            esd_rerun::Error,
            esd_dataset::Error
        );
        if cause.is::<std::io::Error>() {
            return ExitClass::Environment;
        }
    }
    ExitClass::Data
}
