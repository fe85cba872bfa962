# Tests mirror the source tree: tests/<area>/CMakeLists.txt.
closecap_add_subfolders()
