#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mpcfolio_fuzz::mjcf_rewrite(data);
});
