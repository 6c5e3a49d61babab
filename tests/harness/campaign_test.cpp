// Campaigns beyond one machine (harness/campaign.hpp, docs/scale-out.md): `--shard auto` from a
// Slurm array task's or a Kubernetes Indexed Job pod's variables, and refused, naming --shard and
// the variable, for anything else; a campaign folder's records written, resumed and merged, and
// a merge refusing a missing, damaged, foreign or extra record by its file and field.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "core/error.hpp"
#include "harness/campaign.hpp"

namespace mastsim::harness {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A fixed environment: the variables given, nothing else.
Environment env_of(std::map<std::string, std::string> vars) {
  return [vars = std::move(vars)](const char* name) -> const char* {
    const auto it = vars.find(name);
    return it == vars.end() ? nullptr : it->second.c_str();
  };
}

// The InputError `f` throws: "SOURCE: FIELD: ..." with the expected source and field.
template <class F>
void expect_refused(F f, const std::string& source, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "accepted; expected a refusal naming " << source << " / " << field;
  } catch (const InputError& e) {
    EXPECT_EQ(e.source(), source) << e.what();
    EXPECT_EQ(e.field(), field) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
  }
}

void expect_shard(const Shard& s, int k, int n) {
  EXPECT_EQ(s.k, k);
  EXPECT_EQ(s.n, n);
}

TEST(ShardAuto, ExplicitKOverN) {
  expect_shard(resolve_shard("2/3", 0, env_of({})), 2, 3);
  // K/N ignores the batch system's variables.
  expect_shard(resolve_shard("1/1", 0, env_of({{"SLURM_ARRAY_TASK_ID", "7"}})), 1, 1);
  for (const char* bad : {"3/2", "0/2", "2", "a/b", "1/2/3", "-1/2", "1/0", "1/100001", ""})
    expect_refused([&] { resolve_shard(bad, 0, env_of({})); }, "--shard", bad);
  expect_refused([] { resolve_shard("1/2", 3, env_of({})); }, "--shard-count", "3");
}

TEST(ShardAuto, SlurmArrayTask) {
  // --array=0-2: task 1 is shard 2 of 3.
  expect_shard(resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_MIN", "0"}, {"SLURM_ARRAY_TASK_MAX", "2"},
                                              {"SLURM_ARRAY_TASK_COUNT", "3"}, {"SLURM_ARRAY_TASK_STEP", "1"}})),
               2, 3);
  // --array=5-9: task 5 is shard 1 of 5 (no STEP or MAX set: a step of 1).
  expect_shard(resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "5"}, {"SLURM_ARRAY_TASK_MIN", "5"}, {"SLURM_ARRAY_TASK_COUNT", "5"}})), 1, 5);
  // --array=0-18:2: task 18 is shard 10 of 10.
  expect_shard(resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "18"}, {"SLURM_ARRAY_TASK_MIN", "0"}, {"SLURM_ARRAY_TASK_MAX", "18"},
                                              {"SLURM_ARRAY_TASK_COUNT", "10"}, {"SLURM_ARRAY_TASK_STEP", "2"}})),
               10, 10);
  // A re-submission of task 1 of a 3-task array (--array=1, --shard-count 3): shard 2 of 3,
  // although the new array's own min and count are 1 and 1.
  expect_shard(resolve_shard("auto", 3, env_of({{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_MIN", "1"}, {"SLURM_ARRAY_TASK_COUNT", "1"}})), 2, 3);
}

TEST(ShardAuto, KubernetesIndexedJob) {
  expect_shard(resolve_shard("auto", 4, env_of({{"JOB_COMPLETION_INDEX", "0"}})), 1, 4);
  expect_shard(resolve_shard("auto", 4, env_of({{"JOB_COMPLETION_INDEX", "3"}})), 4, 4);
  expect_refused([] { resolve_shard("auto", 0, env_of({{"JOB_COMPLETION_INDEX", "3"}})); }, "--shard-count", "");
  expect_refused([] { resolve_shard("auto", 3, env_of({{"JOB_COMPLETION_INDEX", "3"}})); }, "--shard", "JOB_COMPLETION_INDEX");
}

TEST(ShardAuto, AnythingElseIsRefused) {
  expect_refused([] { resolve_shard("auto", 0, env_of({})); }, "--shard", "auto");
  expect_refused([] { resolve_shard("auto", 2, env_of({{"SLURM_ARRAY_TASK_ID", "0"}, {"JOB_COMPLETION_INDEX", "0"}})); }, "--shard", "auto");
  // A Slurm task without its array's min or count (an old Slurm, or the variable set by hand).
  expect_refused([] { resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_COUNT", "3"}})); }, "--shard",
                 "SLURM_ARRAY_TASK_MIN");
  expect_refused([] { resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "1"}, {"SLURM_ARRAY_TASK_MIN", "0"}})); }, "--shard",
                 "SLURM_ARRAY_TASK_COUNT");
  for (const char* v : {"x", "-1", "1.5", "", " 1", "99999999999"})
    expect_refused([&] { resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", v}, {"SLURM_ARRAY_TASK_MIN", "0"}, {"SLURM_ARRAY_TASK_COUNT", "3"}})); },
                   "--shard", "SLURM_ARRAY_TASK_ID");
  expect_refused([] { resolve_shard("auto", 3, env_of({{"JOB_COMPLETION_INDEX", "two"}})); }, "--shard", "JOB_COMPLETION_INDEX");
  // --array=1,4,9: not one range with one step; the indices do not say which shard a task is.
  expect_refused([] {
    resolve_shard("auto", 0, env_of({{"SLURM_ARRAY_TASK_ID", "4"}, {"SLURM_ARRAY_TASK_MIN", "1"}, {"SLURM_ARRAY_TASK_MAX", "9"}, {"SLURM_ARRAY_TASK_COUNT", "3"}}));
  }, "--shard", "SLURM_ARRAY_TASK_MAX");
  // A task beyond --shard-count.
  expect_refused([] { resolve_shard("auto", 3, env_of({{"SLURM_ARRAY_TASK_ID", "3"}})); }, "--shard", "SLURM_ARRAY_TASK_ID");
  expect_refused([] { resolve_shard("auto", -1, env_of({{"JOB_COMPLETION_INDEX", "0"}})); }, "--shard-count", "-1");
}

class CampaignFolderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string t = (fs::temp_directory_path() / "mastsim_campaign_test_XXXXXX").string();
    ASSERT_NE(::mkdtemp(t.data()), nullptr);
    dir_ = t;
  }
  void TearDown() override { fs::remove_all(dir_); }
  CampaignFolder folder(const std::string& name, int seed) const {
    return CampaignFolder(dir_ / name, json{{"mastsim_test", 1}, {"seed", seed}}, "test", "mastsim_test", "trials", "trial");
  }
  static void write(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }
  static std::string read(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  fs::path dir_;
};

TEST_F(CampaignFolderTest, ShardsWriteTheirRecordsAndTheMergeReadsThemInOrder) {
  const CampaignFolder a = folder("R", 1);
  a.check();
  for (const int k : {2, 1, 3}) {
    const Shard s{k, 3};
    for (int u = 0; u < 7; ++u)
      if (s.owns(u)) a.write(u, json{{"u", u}, {"x", 0.1 * u}});
  }
  EXPECT_TRUE(a.done(4).has_value());
  EXPECT_EQ((*a.done(4))["u"], 4);
  const std::vector<json> all = CampaignFolder::open(dir_ / "R", "test", "mastsim_test", "trials", "trial").collect(7);
  ASSERT_EQ(all.size(), 7u);
  for (int u = 0; u < 7; ++u) EXPECT_EQ(all[u]["x"].get<double>(), 0.1 * u);
  // The same campaign again: accepted (a resumed or re-queued shard); another: refused.
  a.check();
  expect_refused([&] { folder("R", 2).check(); }, (dir_ / "R" / "campaign.json").string(), "campaign");
  fs::create_directories(dir_ / "other");
  write(dir_ / "other" / "x.txt", "x");
  expect_refused([&] { folder("other", 1).check(); }, (dir_ / "other").string(), "--out");
  expect_refused([&] { CampaignFolder::open(dir_ / "other", "test", "mastsim_test", "trials", "trial"); },
                 (dir_ / "other" / "campaign.json").string(), "campaign");
}

TEST_F(CampaignFolderTest, TheMergeRefusesMissingDamagedForeignAndExtraRecords) {
  const CampaignFolder a = folder("R", 1), b = folder("B", 2);
  for (int u = 0; u < 3; ++u) b.write(u, json{{"u", u}});
  a.write(0, json{{"u", 0}});
  a.write(2, json{{"u", 2}});
  expect_refused([&] { a.collect(3); }, (dir_ / "R" / "trials").string(), "trials");
  a.write(1, json{{"u", 1}});
  const fs::path r1 = a.record_path(1);
  const std::string good = read(r1);
  // Cut short (a copy that stopped), another campaign's record, a result changed after it was
  // written, a record renamed to another unit.
  write(r1, good.substr(0, good.size() / 2));
  EXPECT_FALSE(a.done(1).has_value());
  expect_refused([&] { a.collect(3); }, r1.string(), "record");
  fs::copy_file(b.record_path(1), r1, fs::copy_options::overwrite_existing);
  expect_refused([&] { a.collect(3); }, r1.string(), "campaign_hash");
  std::string changed = good;
  changed.replace(changed.find("\"u\": 1"), 6, "\"u\": 5");
  write(r1, changed);
  expect_refused([&] { a.collect(3); }, r1.string(), "result_hash");
  fs::copy_file(a.record_path(2), r1, fs::copy_options::overwrite_existing);
  expect_refused([&] { a.collect(3); }, r1.string(), "unit");
  write(r1, good);
  // A record beyond the campaign's units (a shard of a larger campaign copied in).
  write(a.record_path(3), good);
  expect_refused([&] { a.collect(3); }, a.record_path(3).string(), "unit");
  fs::remove(a.record_path(3));
  EXPECT_EQ(a.collect(3).size(), 3u);
}

}  // namespace
}  // namespace mastsim::harness
