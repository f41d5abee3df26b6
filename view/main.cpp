// armada-view SCENARIO --domain D [--port P]: the live view. It only subscribes — to the agents'
// watch samples (50 Hz of simulated time each), the formation and the status topic — so it
// watches a run on this host or on others without slowing it, and serves view/web/index.html
// with the state as /state.json on 127.0.0.1 (runtime::Watcher and runtime::ViewState build it).
// `armada view` runs this; `armada run --view` starts it beside a run.
#include <chrono>
#include <thread>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "armada/io/scenario.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/observe/tcp_listen.hpp"
#include "armada/runtime/observe/watcher.hpp"
#include "armada/runtime/shared/plant_life.hpp"
#include "view_page.hpp"  // kViewPage: view/web/index.html, embedded by the build

// Last: it includes <resolv.h>, whose `_res` macro would rewrite Eigen's parameters of that name.
#include <httplib.h>

namespace armada {
// The live view's connections: how many are served at once, and how long one may idle.
constexpr std::size_t kViewWorkers = 32;
constexpr std::chrono::seconds kIdleTimeout{1};

namespace {

// How often the view takes what arrived: twice the page's 25 Hz polls.
constexpr std::chrono::milliseconds kPollPeriod{20};

int run_view(const runtime::CommonOptions& common, const std::string& bind, int port, dds::ShutdownSignal& shutdown) {
  const io::LoadedScenario scenario = io::load_scenario(common.scenario_path, {.check_reachability = false});
  if (const std::optional<std::string> problem = runtime::tcp_listen_problem(bind, port)) throw BadInput(*problem);
  runtime::Watcher viewer(scenario.spec, scenario.proto.name(), common.domain_id(), dds::default_config(common.dds_overlay));
  httplib::Server server;
  // Without it, Nagle's algorithm and the browser's delayed ACK hold each kept-alive answer for
  // about 40 ms, which caps the page at about 20 updates a second.
  server.set_tcp_nodelay(true);
  // SO_REUSEADDR only, as tcp_listen_problem checks: a port a page was just served from binds
  // again (TIME_WAIT), a port another view serves does not (httplib's SO_REUSEPORT would share it).
  server.set_socket_options([](int fd) { runtime::reuse_address_only(fd); });
  // One worker thread per connection, from a pool: httplib's default of 8 workers, each held by
  // an idle connection for its 5 s read timeout, let 8 idle clients stall every other for 5 s.
  // So: 32 workers, and a connection that sends nothing for 1 s (or idles 1 s between kept-alive
  // requests) is closed. A page polls every 40 ms, so it never idles that long.
  server.new_task_queue = [] { return new httplib::ThreadPool(kViewWorkers); };
  server.set_read_timeout(kIdleTimeout);
  server.set_keep_alive_timeout(kIdleTimeout.count());
  server.Get("/", [](const httplib::Request&, httplib::Response& res) { res.set_content(kViewPage, "text/html; charset=utf-8"); });
  server.Get("/state.json", [&](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-store");
    res.set_content(viewer.state_json(), "application/json");
  });
  const int bound = port == 0 ? server.bind_to_any_port(bind) : (server.bind_to_port(bind, port) ? port : -1);
  if (bound < 0) {
    spdlog::error("cannot listen on {}:{} (taken since it was checked? choose another with --port)", bind, port);
    return kExitBadInput;
  }
  std::thread http([&] { server.listen_after_bind(); });
  spdlog::info("live view of {} on domain {}: http://{}:{}/", scenario.proto.name(), common.domain_id(), bind, bound);
  std::printf("armada view: http://%s:%d/\n", bind.c_str(), bound);
  std::fflush(stdout);
  // The view waits for no plant and outlives it: the run's end is said, and its last state served.
  runtime::PlantLife plant({.appear_within = std::nullopt, .gone_after = std::nullopt}, runtime::SteadyClock::now());
  while (!shutdown.requested()) {
    viewer.poll();
    if (plant.end() == runtime::PlantLife::End::kNone &&
        plant.update(runtime::SteadyClock::now(), viewer.plant()) != runtime::PlantLife::End::kNone) {
      spdlog::info("the run ended ({}); serving its last state until stopped",
                   plant.why().empty() ? "the plant is done" : plant.why());
    }
    std::this_thread::sleep_for(kPollPeriod);
  }
  server.stop();
  http.join();
  if (viewer.rejected() > 0) spdlog::warn("{} malformed watch samples ignored", viewer.rejected());
  return kExitOk;
}

}  // namespace
}  // namespace armada

int main(int argc, char** argv) {
  std::string bind = "127.0.0.1";
  int port = armada::runtime::options::kDefaultViewPort;
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada view",
       .about = "armada view: a live view of a run in the browser; subscribes only, so it never slows the run.",
       .log_name = [] { return std::string("view"); },
       .in_the_loop = false,  // an observer: never above the loop
       .keeps_up_in_lockstep = false,
       // It waits for no one and reads the watch topics of either mode alike: --mode and
       // --start-timeout are refused, not silently ignored.
       .role = armada::runtime::options::kView},
      [&](CLI::App& app) {
        app.add_option("--port", port, "TCP port of the page (0: any free one, printed)")
            ->capture_default_str()
            ->check(armada::runtime::number_in(0, 65535));
        app.add_option("--bind", bind, "Address to serve on; keep the default unless others must see the page")
            ->capture_default_str();
      },
      [&](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
        return armada::run_view(common, bind, port, shutdown);
      });
}
