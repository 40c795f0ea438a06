//! Episode and experiment configurations (TOML): parse and validate, never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mpcrl::episode::RawEpisode;
use mpcrl::config::ExperimentConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(raw) = toml::from_str::<RawEpisode>(text) {
        let _ = raw.validate("fuzz");
    }
    let _ = ExperimentConfig::parse("fuzz", text);
});
