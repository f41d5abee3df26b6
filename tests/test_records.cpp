// io/ writers for other tools: the MCAP layout the spec fixes (checked byte by byte here; an
// independent reader checks it in test_outputs.cpp) and the report's model-side helpers.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <vector>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <zlib.h>

#include "armada/core/formation.hpp"
#include "armada/io/analysis_report.hpp"
#include "armada/io/exit_codes.hpp"
#include "armada/io/mcap.hpp"
#include "armada/io/report.hpp"
#include "armada/io/trajectory_csv.hpp"
#include "telemetry.pb.h"

namespace armada::io {
namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

template <typename T>
T le(const std::string& bytes, std::size_t at) {
  T v = 0;
  for (std::size_t i = 0; i < sizeof(T); ++i) v |= static_cast<T>(static_cast<T>(static_cast<unsigned char>(bytes[at + i])) << (8 * i));
  return v;
}

const std::string kMagic("\x89MCAP0\r\n", 8);

// trajectory.csv's cells come from std::to_chars, which the standard defines to print what
// printf prints: checked here against snprintf on the values where formatting differs most
// (zeros of either sign, NaNs of either sign, infinities, subnormals, ties, the extremes).
TEST(TrajectoryWriter, CellsAreExactlyWhatPrintfPrints) {
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> values = {0.0,   -0.0,   nan,     -nan,    inf,      -inf,  4.9e-324, -2.2250738585072009e-308,
                                      1.0 / 128, 0.5,  2.5e-10, 1.0e300, 123456789.5, -1.0 / 3.0, 1.7976931348623157e308, 1e-5};
  core::SystemSpec spec;
  const std::size_t arms = (values.size() + 7) / 8;  // eight cells per arm
  for (std::size_t i = 0; i < arms; ++i) {
    core::ArmSpec arm;
    arm.id = static_cast<std::uint32_t>(i + 1);
    spec.arms.push_back(arm);
  }
  spec.formations.push_back(core::FormationRevision{.revision = 1, .t_effective_s = 0.0, .edges = {}});
  std::vector<core::ArmState> states(arms);
  std::vector<core::Vec2> tau(arms, core::Vec2::Zero());
  Eigen::VectorXd p = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(2 * arms));
  for (std::size_t c = 0; c < 8 * arms; ++c) {
    const double v = values[c % values.size()];
    const std::size_t arm = c / 8;
    switch (c % 8) {
      case 0: states[arm].q[0] = v; break;
      case 1: states[arm].q[1] = v; break;
      case 2: states[arm].q_dot[0] = v; break;
      case 3: states[arm].q_dot[1] = v; break;
      case 4: tau[arm][0] = v; break;
      case 5: tau[arm][1] = v; break;
      case 6: p[static_cast<Eigen::Index>(2 * arm)] = v; break;
      default: p[static_cast<Eigen::Index>(2 * arm + 1)] = v; break;
    }
  }
  const std::string path = (std::filesystem::temp_directory_path() / ("armada-rows-" + std::to_string(::getpid()) + ".csv")).string();
  const std::vector<double> times = {0.0, 1.0000005, 12345.678901, 1e20};
  {
    TrajectoryWriter writer(path, spec, 1);
    for (std::size_t k = 0; k < times.size(); ++k) writer.write(static_cast<std::int64_t>(k), times[k], states, tau, p, spec.formations.front());
    writer.finish();
  }
  std::ifstream in(path);
  std::string header, row;
  std::getline(in, header);
  for (const double t : times) {
    ASSERT_TRUE(std::getline(in, row));
    char cell[512];
    std::snprintf(cell, sizeof cell, "%.6f,%u", t, 1u);
    std::string expected = cell;
    for (std::size_t c = 0; c < 8 * arms; ++c) {
      std::snprintf(cell, sizeof cell, ",%.9g", values[c % values.size()]);
      expected += cell;
    }
    EXPECT_EQ(row, expected);
  }
  std::filesystem::remove(path);
}

// analyze --delay's searches stop before an eigenproblem passes 2,500 dimensions.
TEST(DelayAnalysis, SearchesStopBeforeTheEigenproblemPassesItsLimit) {
  const DelayOptions asked{.enabled = true, .max_own_delay_steps = 10, .max_neighbour_delay_steps = 1000};
  const DelaySearchLimits four = delay_search_limits(4, asked);
  EXPECT_EQ(four.own_steps, 10);              // 16·11 = 176 dimensions: as asked
  EXPECT_EQ(four.neighbour_steps, 310);       // 16 + 8·310 = 2496 <= 2500 < 16 + 8·311
  const DelaySearchLimits eight = delay_search_limits(8, asked);
  EXPECT_EQ(eight.neighbour_steps, 154);      // 32 + 16·154 = 2496
  const DelaySearchLimits hundred = delay_search_limits(100, asked);
  EXPECT_EQ(hundred.own_steps, 5);            // 400·6 = 2400 <= 2500 < 400·7
  EXPECT_EQ(hundred.neighbour_steps, 10);     // 400 + 200·10 = 2400 (2500 - 400) / 200 = 10.5
  const DelayOptions small{.enabled = true, .max_own_delay_steps = 2, .max_neighbour_delay_steps = 20};
  EXPECT_EQ(delay_search_limits(4, small).neighbour_steps, 20);  // below the limit: as asked
  EXPECT_EQ(delay_search_limits(4, small).own_steps, 2);
  for (const int n : {2, 3, 4, 8, 32, 100, 416}) {
    const DelaySearchLimits l = delay_search_limits(n, asked);
    EXPECT_LE(4 * n * (l.own_steps + 1), kMaxDelayDimension) << n;
    EXPECT_LE(4 * n + 2 * n * l.neighbour_steps, kMaxDelayDimension) << n;
  }
}

// A writer killed mid-record (dropped unfinished, its last chunk torn) is gone on with: the whole
// chunks are kept, the torn tail cut, the channel keeps its id, and the finished file counts
// every message kept and written after.
TEST(Mcap, AKilledWritersPartialIsGoneOnWithFromItsLastWholeChunk) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("armada-mcap-continue-" + std::to_string(::getpid()) + ".mcap")).string();
  const auto write_steps = [](McapWriter& w, std::uint16_t channel, int from, int to) {
    for (int k = from; k < to; ++k) {
      armada::telemetry::JointState m;
      m.set_step(static_cast<std::uint64_t>(k));
      w.write(channel, static_cast<std::uint64_t>(k) * 1000000u, 0, m);
    }
  };
  std::uint16_t first_channel = 0;
  {
    McapWriter killed(path, 256);
    first_channel = killed.add_channel(killed.add_schema(*armada::telemetry::JointState::descriptor()), "/a");
    write_steps(killed, first_channel, 0, 60);
  }  // not finished: as a kill leaves it (the open chunk's messages are lost with it)
  const auto size = std::filesystem::file_size(path + ".partial");
  std::filesystem::resize_file(path + ".partial", size - 7);  // and the last chunk torn
  std::uint64_t kept = 0;
  {
    McapWriter again(path, 256, true);
    ASSERT_TRUE(again.continued().continued);
    kept = again.continued().messages;
    EXPECT_GT(kept, 10u);
    EXPECT_LT(kept, 60u);
    EXPECT_GT(again.continued().bytes_cut, 0u);
    const std::uint16_t channel = again.add_channel(again.add_schema(*armada::telemetry::JointState::descriptor()), "/a");
    EXPECT_EQ(channel, first_channel);
    write_steps(again, channel, 100, 120);
    EXPECT_EQ(again.message_count(), kept + 20);
    again.finish();
  }
  const std::string bytes = slurp(path);
  std::filesystem::remove(path);
  EXPECT_EQ(bytes.substr(bytes.size() - 8), kMagic);  // finished: summary and footer
  // The Statistics record (0x0B) counts them all: its message count is its first field.
  int chunks = 0;
  std::uint64_t counted = 0;
  for (std::size_t at = 8; at + 9 <= bytes.size() - 8;) {
    const auto op = static_cast<unsigned char>(bytes[at]);
    if (op == 0x06) ++chunks;
    if (op == 0x0B) counted = le<std::uint64_t>(bytes, at + 9);
    if (op == 0x02) break;  // the footer
    at += 9 + le<std::uint64_t>(bytes, at + 1);
  }
  EXPECT_EQ(counted, kept + 20);
  EXPECT_GT(chunks, 3);
  // Something not an MCAP record at the .partial name is refused, not overwritten.
  std::ofstream(path + ".partial") << "my notes";
  EXPECT_THROW(McapWriter(path, 256, true), armada::BadInput);
  std::filesystem::remove(path + ".partial");
}

TEST(Mcap, FileHasMagicFooterSummaryAndCrcsWhereTheSpecPutsThem) {
  const std::string path = (std::filesystem::temp_directory_path() / ("armada-mcap-" + std::to_string(::getpid()) + ".mcap")).string();
  {
    McapWriter writer(path, 256);  // small chunks: several of them
    const std::uint16_t schema = writer.add_schema(*armada::telemetry::JointState::descriptor());
    EXPECT_EQ(writer.add_schema(*armada::telemetry::JointState::descriptor()), schema);  // once per type
    const std::uint16_t channel = writer.add_channel(schema, "/arm1/joint_state");
    for (int k = 0; k < 50; ++k) {
      armada::telemetry::JointState m;
      m.set_arm_id(1);
      m.set_step(static_cast<std::uint64_t>(k));
      writer.write(channel, static_cast<std::uint64_t>(k) * 1000000u, 0, m);
    }
    EXPECT_FALSE(std::filesystem::exists(path));  // .partial until finished
    writer.finish();
  }
  const std::string bytes = slurp(path);
  std::filesystem::remove(path);
  ASSERT_GT(bytes.size(), 2 * kMagic.size() + 37);
  EXPECT_EQ(bytes.substr(0, 8), kMagic);
  EXPECT_EQ(bytes.substr(bytes.size() - 8), kMagic);
  EXPECT_EQ(static_cast<unsigned char>(bytes[8]), 0x01u);  // Header first
  // Footer: opcode 0x02, length 20, summary start, summary offset start, summary CRC.
  const std::size_t footer = bytes.size() - 8 - 29;
  ASSERT_EQ(static_cast<unsigned char>(bytes[footer]), 0x02u);
  EXPECT_EQ(le<std::uint64_t>(bytes, footer + 1), 20u);
  const auto summary_start = le<std::uint64_t>(bytes, footer + 9);
  const auto offsets_start = le<std::uint64_t>(bytes, footer + 17);
  const auto summary_crc = le<std::uint32_t>(bytes, footer + 25);
  ASSERT_LT(summary_start, offsets_start);
  ASSERT_LT(offsets_start, footer);
  // Data End (13 bytes) ends where the summary starts, and carries the data section's CRC.
  const std::size_t data_end = summary_start - 13;
  ASSERT_EQ(static_cast<unsigned char>(bytes[data_end]), 0x0Fu);
  const auto data_crc = le<std::uint32_t>(bytes, data_end + 9);
  EXPECT_EQ(data_crc, static_cast<std::uint32_t>(::crc32(0, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(data_end))));
  EXPECT_EQ(static_cast<unsigned char>(bytes[summary_start]), 0x03u);  // the summary opens with the schema
  EXPECT_EQ(summary_crc, static_cast<std::uint32_t>(::crc32(0, reinterpret_cast<const Bytef*>(bytes.data() + summary_start),
                                                           static_cast<uInt>(footer + 25 - summary_start))));
  // Every record from the offsets to the footer is a Summary Offset (0x0E) of 17 bytes.
  for (std::size_t at = offsets_start; at < footer; at += 26) {
    EXPECT_EQ(static_cast<unsigned char>(bytes[at]), 0x0Eu) << at;
    EXPECT_EQ(le<std::uint64_t>(bytes, at + 1), 17u) << at;
  }
  // The data section walks record by record from the header to Data End: several chunks.
  int chunks = 0;
  for (std::size_t at = 8; at < data_end;) {
    if (static_cast<unsigned char>(bytes[at]) == 0x06) ++chunks;
    at += 9 + le<std::uint64_t>(bytes, at + 1);
    ASSERT_LE(at, data_end);
  }
  EXPECT_GT(chunks, 3);
}

TEST(Mcap, AnUnwritableFileIsNamedInTheError) {
  try {
    McapWriter writer("/nonexistent-dir/record.mcap");
    FAIL() << "opened a file in a directory that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-dir/record.mcap.partial"), std::string::npos) << e.what();
  }
}

// A recorder that heard nothing (no plant on its domain) abandons its record: an earlier record
// at that path is kept as it was, and no .partial is left. And --out is checked before anything
// is opened: a slip never replaces the scenario or a file that is not a record.
TEST(Mcap, AnAbandonedRecordLeavesAnEarlierOneAndRefusesToReplaceOtherFiles) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("armada-mcap-out-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "record.mcap").string();
  {
    McapWriter earlier(path);
    earlier.finish();
  }
  const std::string before = slurp(path);
  ASSERT_EQ(before.substr(0, 8), kMagic);
  {
    McapWriter nothing(path);
    EXPECT_EQ(slurp(path), before);  // untouched while the new one is .partial
    nothing.abandon();
  }
  EXPECT_EQ(slurp(path), before);
  EXPECT_FALSE(std::filesystem::exists(path + ".partial"));

  check_record_destination(path, "");  // an earlier record may be replaced
  check_record_destination((dir / "new.mcap").string(), "");
  std::ofstream(dir / "notes.txt") << "precious";
  std::ofstream(dir / "scenario.txtpb") << "arms { id: 1 }";
  const auto refused = [](const std::string& out, const std::string& scenario, const std::string& message) {
    try {
      check_record_destination(out, scenario);
      ADD_FAILURE() << out << " accepted";
    } catch (const armada::BadInput& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
  };
  refused("", "", "--out is empty");
  refused(dir.string(), "", "is a directory: give a file name, e.g. --out " + (dir / "record.mcap").string());
  refused(dir.string() + "/", "", "is a directory");
  refused((dir / "notes.txt").string(), "", "exists and is not an MCAP record: not replacing it");
  refused((dir / "scenario.txtpb").string(), (dir / "scenario.txtpb").string(), "is the scenario file itself");
  refused((dir / "missing" / "r.mcap").string(), "", "missing does not exist");
  EXPECT_EQ(slurp((dir / "notes.txt").string()), "precious");
  std::filesystem::remove_all(dir);
}

TEST(Report, TheDesiredFormationIsRealisedBesideTheArms) {
  // A unit square with a diagonal, slightly wrong and shifted: the realisation has the exact
  // distances and stays where the points were (no drift of the whole shape).
  const core::Formation square(4, {{0, 1, 1.0}, {1, 2, 1.0}, {2, 3, 1.0}, {3, 0, 1.0}, {0, 2, std::sqrt(2.0)}});
  Eigen::VectorXd x(8);
  x << 10.0, 5.0, 11.05, 5.0, 11.0, 6.02, 9.98, 6.0;
  const Eigen::VectorXd fitted = realise_formation(square, x);
  EXPECT_LT(square.distance_errors(fitted).cwiseAbs().maxCoeff(), 1e-12);  // the solver's own tolerance
  EXPECT_LT((fitted - x).cwiseAbs().maxCoeff(), 0.05);  // within the starting error of the points
  // Already exact: returned unchanged.
  EXPECT_EQ(realise_formation(square, fitted), fitted);
}

}  // namespace
}  // namespace armada::io
