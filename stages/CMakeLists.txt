# One stage per folder; each folder calls closecap_add_plugin().
closecap_add_subfolders()
