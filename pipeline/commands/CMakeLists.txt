# closecap run | plan | check | status | clean | reproduce
closecap_add_plugin(closecap_engine_commands SOURCES engine_commands.cpp)
