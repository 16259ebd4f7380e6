// config/simulated_layout.yaml is what track.launch and process use for the built-in simulated rig:
// it must be exactly the simulator's layout for its default options (seed 1, 300 + 7 markers).
#include <gtest/gtest.h>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

TEST(SimulatedLayout, ShippedFileMatchesTheDefaultSimulator) {
  const std::string dir = MIRROR_MOCAP_SOURCE_DIR;
  const core::MarkerLayout shipped = core::loadLayout(dir + "/config/simulated_layout.yaml", 4, true);
  const sim::Simulator simulator(core::loadRig(dir + "/config/rig.yaml"), sim::SimOptions());
  const core::MarkerLayout& expected = simulator.layout();
  ASSERT_EQ(shipped.markers.size(), expected.markers.size());
  EXPECT_EQ(shipped.headMarkerIndices(), expected.headMarkerIndices());
  for (std::size_t i = 0; i < expected.markers.size(); ++i) {
    const auto& a = shipped.markers[i];
    const auto& b = expected.markers[i];
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.colour_class, b.colour_class);
    EXPECT_EQ(a.head_marker, b.head_marker);
    EXPECT_LT((a.neutral_position - b.neutral_position).norm(), 1e-9) << "marker " << b.id;
  }
}
