# closecap_ply: point clouds and triangle meshes in PLY (reader: ascii and
# binary little/big endian; writer: binary little endian, deterministic bytes).
add_library(closecap_ply STATIC ply.cpp)
target_link_libraries(closecap_ply PUBLIC closecap_core)
