# Google Benchmark programs (scripts/bench.sh runs them).
closecap_add_subfolders()
