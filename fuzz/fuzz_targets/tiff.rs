//! Fuzz target: see `codedcam_cli::fuzz::tiff`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: codedcam_cli::fuzz::init(), |data: &[u8]| {
    let _ = codedcam_cli::fuzz::tiff(data);
});
