# closecap-record and closecap-liberty-sim live here.
closecap_add_subfolders()
