# Bake the bundled samples as part of a CMake build: one custom command per map, each with the
# depfile `cubebake bake --depfile` writes (CMake 3.20+ reads it with the Ninja and Makefile
# generators), so a build rebakes a map when its input or ../cubebake.toml (the settings) change.
#
#   cmake -S examples/cmake -B build -G Ninja && cmake --build build
cmake_minimum_required(VERSION 3.20)
project(cubebake_example NONE)

find_program(CUBEBAKE cubebake REQUIRED)
set(SAMPLES "${CMAKE_CURRENT_SOURCE_DIR}/../../sample_envmaps")
# the build runs in the binary folder, where no config file is found upward: name it
set(CONFIG "${CMAKE_CURRENT_SOURCE_DIR}/../cubebake.toml")

set(sidecars)
foreach(input sun_sky.hdr studio.exr labelled_faces.exr single_texel.exr)
  get_filename_component(name "${input}" NAME_WE)
  set(out "${CMAKE_CURRENT_BINARY_DIR}/out/${name}")
  add_custom_command(
    OUTPUT "${out}/${name}.json"
    COMMAND "${CUBEBAKE}" bake "${SAMPLES}/${input}" -o "${out}" --config "${CONFIG}" --depfile "${out}.d"
    DEPENDS "${SAMPLES}/${input}"
    DEPFILE "${out}.d"
    COMMENT "cubebake ${input}"
    VERBATIM)
  list(APPEND sidecars "${out}/${name}.json")
endforeach()
add_custom_target(bake ALL DEPENDS ${sidecars})
