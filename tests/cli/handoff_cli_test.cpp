// `mastsim handoff` at the command line: bad input gets one line naming the file, line and field
// (exit 2) and leaves nothing behind; the scorer scores a user's own predictions file.
#include <gtest/gtest.h>

#include "tests/cli/cli_util.hpp"

namespace {

using namespace clitest;

class HandoffCli : public CliTest {
 protected:
  // A hand-written benchmark folder: two targets, their truth in one next camera.
  fs::path tiny() {
    const fs::path d = dir_ / "D";
    fs::create_directories(d / "truth");
    write_text(d / "targets.csv", "target,kind,left_u,left_v,right_u,right_v\nit/a,rock,10,20,5,20\nit/b,terrain,30,40,25,40\n");
    write_text(d / "truth" / "targets.csv",
               "target,camera,u,v,x,y,z,range_m,texture,edge_px,view_change_deg,visible\n"
               "it/a,navcam_left,100.25,200.5,6,0,0,6,10,60,5,1\n"
               "it/b,navcam_left,300,400,6,1,0,6.1,10,60,5,1\n");
    return d;
  }
};

TEST_F(HandoffCli, ScoresAUsersOwnPredictions) {
  const fs::path d = tiny();
  write_text(dir_ / "mine.csv", "target,camera,u,v,status,score,time_us\nit/a,navcam_left,100.75,200.5,ok,0.9,\nit/b,navcam_left,,,low_score,,\n");
  const Result r = run({"handoff", "score", d.string(), (dir_ / "mine.csv").string(), "--out", (dir_ / "R").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string rep = read_text(dir_ / "R" / "report.json");
  // One ok row 0.5 px off (exact in binary), one flagged failure.
  EXPECT_NE(rep.find("\"median_px\": 0.5"), std::string::npos) << rep.substr(0, 400);
  EXPECT_NE(rep.find("\"failure_rate\": 0.5"), std::string::npos);
}

TEST_F(HandoffCli, BadInputNamesFileLineAndField) {
  const fs::path d = tiny();
  write_text(dir_ / "bad.csv", "target,camera,u,v,status,score,time_us\nit/a,navcam_left,1e400,200.5,ok,0.9,\n");
  expect_input_error(run({"handoff", "score", d.string(), (dir_ / "bad.csv").string(), "--out", (dir_ / "R").string()}),
                     (dir_ / "bad.csv").string(), 2, "u");
  EXPECT_FALSE(fs::exists(dir_ / "R"));
  write_text(dir_ / "cam.csv", "target,camera,u,v,status,score,time_us\nit/a,pancam_left,1,2,ok,,\n");
  expect_input_error(run({"handoff", "score", d.string(), (dir_ / "cam.csv").string(), "--out", (dir_ / "R").string()}),
                     (dir_ / "cam.csv").string(), 2, "camera");
  // Not a dataset: refused as such; an unknown method names --method.
  const Result nd = run({"handoff", "run", d.string(), "--out", (dir_ / "P").string()});
  EXPECT_EQ(nd.status, 2) << nd.err;
  EXPECT_NE(nd.err.find("not a mastsim dataset"), std::string::npos) << nd.err;
  EXPECT_FALSE(fs::exists(dir_ / "P"));
  const Result m = run({"handoff", "run", d.string(), "--method", "sift", "--out", (dir_ / "P").string()});
  EXPECT_EQ(m.status, 2);
  EXPECT_EQ(m.err.rfind("mastsim: --method: ", 0), 0u) << m.err;
  const Result e = run({"handoff", "experiment", "--from", "hazcam", "--to", "pancam", "--out", (dir_ / "E").string()});
  EXPECT_EQ(e.status, 2);
  EXPECT_EQ(e.err.rfind("mastsim: --from: ", 0), 0u) << e.err;
  EXPECT_FALSE(fs::exists(dir_ / "E"));
}

}  // namespace
