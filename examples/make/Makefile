# Bake the bundled samples with make: one `cubebake bake` per map, each writing a depfile that
# names every file the bake read (the input, or the six faces of a {face} pattern, and the
# cubebake.toml above this folder), so make rebakes a map when any of them changes.
#
#   make              bake what is out of date (the first time: everything)
#   make clean
#
# The settings are in ../cubebake.toml. A map that make runs again although its input and
# settings are unchanged (a touched file) is skipped by cubebake itself (same sha256, settings
# and version), which refreshes its outputs' times.
CUBEBAKE ?= cubebake
SAMPLES ?= ../../sample_envmaps
OUT ?= out

# name and input of each map
MAPS := sun_sky studio labelled_faces single_texel
input_sun_sky := $(SAMPLES)/sun_sky.hdr
input_studio := $(SAMPLES)/studio.exr
input_labelled_faces := $(SAMPLES)/labelled_faces.exr
input_single_texel := $(SAMPLES)/single_texel.exr

.PHONY: all clean
all: $(foreach m,$(MAPS),$(OUT)/$(m)/$(m).json)

# the sidecar, written last, stands for all of a map's outputs
define bake_rule
$(OUT)/$(1)/$(1).json: $$(input_$(1))
	$$(CUBEBAKE) bake $$< -o $(OUT)/$(1) --depfile $(OUT)/$(1).d
endef
$(foreach m,$(MAPS),$(eval $(call bake_rule,$(m))))

-include $(wildcard $(OUT)/*.d)

clean:
	rm -rf $(OUT)
