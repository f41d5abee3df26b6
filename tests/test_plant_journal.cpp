// io/plant_journal: the plant's checkpoint read back as written, cut at a torn or corrupt batch
// (a host crash mid-write), and refused when it is not a checkpoint.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "armada/io/exit_codes.hpp"
#include "armada/io/plant_journal.hpp"

namespace armada::io {
namespace {

class PlantJournalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (std::filesystem::temp_directory_path() /
             ("armada-journal-" + std::to_string(::getpid()) + "-" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name()))
                .string();
  }
  void TearDown() override { std::filesystem::remove(path_); }

  static JournalEntry command(std::uint32_t arm, std::int64_t step, double tau0) {
    JournalEntry e;
    e.kind = JournalEntry::Kind::kCommand;
    e.arm = arm;
    e.step = step;
    e.tau[0] = tau0;
    e.tau[1] = -tau0 / 3.0;  // not a round number: the bits must survive
    e.now_ns = 1'000'000 * step + arm;
    e.round_trip_us = 41.5;
    return e;
  }

  // Three steps: two commands each, a refresh, a refusal and a resume in the second.
  void write_three_steps() {
    JournalWriter w = JournalWriter::create(path_, {.run_nonce = 0xfeedu,
                                                    .started_realtime_ns = 123,
                                                    .fingerprint = {{"mode", "lockstep"}, {"duration", "20"}}});
    for (std::int64_t k = 0; k < 3; ++k) {
      w.add(command(0, k, 0.1 * static_cast<double>(k + 1)));
      w.add(command(1, k, -0.7));
      JournalEntry r;
      r.kind = JournalEntry::Kind::kRefresh;
      r.now_ns = 5 + k;
      w.add(r);
      if (k == 1) {
        JournalEntry x;
        x.kind = JournalEntry::Kind::kRejected;
        x.reason = 1;
        w.add(x);
        JournalEntry resumed;  // a plant resumed here: what the summary lists of it
        resumed.kind = JournalEntry::Kind::kResumed;
        resumed.step = 1;
        resumed.down_ns = 1'500'000'000;
        resumed.replay_ns = 140'000'000;
        resumed.torn = true;
        w.add(resumed);
      }
      w.apply(1'000'000 * k + 600'000, k == 2);
    }
  }

  std::string path_;
};

TEST_F(PlantJournalTest, WhatIsWrittenIsReadBackBitForBit) {
  write_three_steps();
  JournalReader r(path_);
  EXPECT_EQ(r.header().run_nonce, 0xfeedu);
  EXPECT_EQ(r.header().started_realtime_ns, 123);
  EXPECT_EQ(r.header().fingerprint.at("duration"), "20");
  std::vector<JournalEntry> batch;
  for (std::int64_t k = 0; k < 3; ++k) {
    ASSERT_TRUE(r.next(batch)) << "step " << k;
    ASSERT_EQ(batch.size(), k == 1 ? 6u : 4u);
    if (k == 1) {
      EXPECT_EQ(batch[4].kind, JournalEntry::Kind::kResumed);
      EXPECT_EQ(batch[4].down_ns, 1'500'000'000);
      EXPECT_EQ(batch[4].replay_ns, 140'000'000);
      EXPECT_TRUE(batch[4].torn);
    }
    EXPECT_EQ(batch[0].kind, JournalEntry::Kind::kCommand);
    EXPECT_EQ(batch[0].step, k);
    EXPECT_EQ(batch[0].tau[0], 0.1 * static_cast<double>(k + 1));  // exact: the bits, not a print
    EXPECT_EQ(batch[0].tau[1], -batch[0].tau[0] / 3.0);
    EXPECT_EQ(batch[1].arm, 1u);
    EXPECT_EQ(batch[2].kind, JournalEntry::Kind::kRefresh);
    EXPECT_EQ(batch.back().kind, JournalEntry::Kind::kApply);
    EXPECT_EQ(batch.back().now_ns, 1'000'000 * k + 600'000);
    EXPECT_EQ(batch.back().overrun, k == 2);
  }
  EXPECT_FALSE(r.next(batch));
  EXPECT_FALSE(r.torn());
  EXPECT_EQ(r.valid_bytes(), std::filesystem::file_size(path_));
}

// A crash mid-write leaves part of a batch: reading stops at the last whole one, and an append
// goes on from there, leaving a journal that reads whole again.
TEST_F(PlantJournalTest, ATornLastBatchIsCutAndTheJournalGoesOnFromTheLastWholeStep) {
  write_three_steps();
  const auto size = std::filesystem::file_size(path_);
  std::filesystem::resize_file(path_, size - 5);
  std::uint64_t valid = 0;
  {
    JournalReader r(path_);
    std::vector<JournalEntry> batch;
    ASSERT_TRUE(r.next(batch));
    ASSERT_TRUE(r.next(batch));
    EXPECT_FALSE(r.next(batch));
    EXPECT_TRUE(r.torn());
    valid = r.valid_bytes();
    EXPECT_LT(valid, size - 5);
  }
  {
    JournalWriter w = JournalWriter::append(path_, valid);
    w.add(command(0, 2, 9.0));
    w.apply(7, false);
  }
  JournalReader r(path_);
  std::vector<JournalEntry> batch;
  ASSERT_TRUE(r.next(batch));
  ASSERT_TRUE(r.next(batch));
  ASSERT_TRUE(r.next(batch));
  EXPECT_EQ(batch[0].tau[0], 9.0);
  EXPECT_FALSE(r.next(batch));
  EXPECT_FALSE(r.torn());
}

TEST_F(PlantJournalTest, AFlippedByteEndsTheReadAtTheBatchBeforeIt) {
  write_three_steps();
  {
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-10, std::ios::end);  // inside the third batch's payload
    f.put('\x5a');
  }
  JournalReader r(path_);
  std::vector<JournalEntry> batch;
  ASSERT_TRUE(r.next(batch));
  ASSERT_TRUE(r.next(batch));
  EXPECT_FALSE(r.next(batch));  // the CRC does not match
  EXPECT_TRUE(r.torn());
}

TEST_F(PlantJournalTest, AFileThatIsNotACheckpointIsRefusedNamingIt) {
  std::ofstream(path_) << "t,q1,q2\n0,1,2\n";
  try {
    JournalReader r(path_);
    FAIL() << "a CSV file read as a checkpoint";
  } catch (const BadInput& e) {
    EXPECT_NE(std::string(e.what()).find("not a plant checkpoint"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path_);
  EXPECT_THROW(JournalReader r(path_), BadInput);  // missing
}

TEST(PlantJournalFingerprint, NamesEveryValueThatDiffers) {
  EXPECT_EQ(fingerprint_mismatch({{"mode", "lockstep"}, {"seed", "1"}}, {{"mode", "lockstep"}, {"seed", "1"}}), "");
  EXPECT_EQ(fingerprint_mismatch({{"mode", "lockstep"}, {"seed", "1"}}, {{"mode", "realtime"}, {"seed", "2"}}),
            "mode: lockstep in the checkpoint, realtime now; seed: 1 in the checkpoint, 2 now");
  EXPECT_EQ(fingerprint_mismatch({{"mode", "lockstep"}}, {}), "mode: lockstep in the checkpoint, nothing now");
}

}  // namespace
}  // namespace armada::io
