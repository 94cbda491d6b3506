//! mpcfolio's built-in model classes, exported as a plugin library: the registrations
//! the host makes statically, loaded through the plugin interface instead
//! (`mpcfolio --plugins DIR`); the tests compare the two.

mpcfolio_plugin_kit::export_plugins! { register: mpcfolio_sysid::register }
