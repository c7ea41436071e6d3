// File: tests/bench/process_cpu.h
//
// Where the CPU goes in the benchmarks that start their own servers
// (store_bench, replicas_bench): the CPU time of every process below this
// one, grouped by what it is, and the whole machine's, read from /proc.
// Header-only; Linux only.
//
// A process's time is user + system of its own threads plus that of its
// reaped children (cutime, cstime), so a PostgreSQL backend that has exited
// still counts, through the postmaster; processes still alive count once,
// themselves. The resolution is the kernel's clock tick (10 ms).
//
// Example:
//   const bench::ChildCpu before = bench::ReadChildCpu();
//   ... work ...
//   const bench::ChildCpu used = bench::ReadChildCpu() - before;
//   state.counters["pg_cpu_ms"] = used.postgres * 1e3 / items;
#ifndef TRANSEG_TESTS_BENCH_PROCESS_CPU_H_
#define TRANSEG_TESTS_BENCH_PROCESS_CPU_H_

#include <sys/types.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

namespace transeg::bench {

// CPU seconds of the processes below this one, by kind.
struct ChildCpu {
  // PostgreSQL: the postmaster and its backends ("postgres").
  double postgres = 0;
  // The object store: Swift's servers (Python) and memcached.
  double object_store = 0;
  // transeg-server replicas.
  double replicas = 0;
  // Anything else below this process.
  double other = 0;

  double total() const { return postgres + object_store + replicas + other; }
  ChildCpu operator-(const ChildCpu& o) const {
    return {postgres - o.postgres, object_store - o.object_store,
            replicas - o.replicas, other - o.other};
  }
};

namespace process_cpu_internal {

struct ProcStat {
  pid_t ppid = 0;
  std::string comm;
  double own = 0;       // utime + stime: its threads
  double children = 0;  // cutime + cstime: its reaped children
};

// Fields of /proc/<pid>/stat; false when the process is gone.
inline bool ReadStat(pid_t pid, ProcStat* out) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(in, line)) return false;
  // comm is in parentheses and may hold spaces: the fields after the last
  // ')' are space-separated, starting with the state (field 3).
  const size_t open = line.find('(');
  const size_t close = line.rfind(')');
  if (open == std::string::npos || close == std::string::npos) return false;
  out->comm = line.substr(open + 1, close - open - 1);
  std::istringstream fields(line.substr(close + 2));
  std::string field;
  long long values[18] = {};
  for (int i = 3; i <= 17 && fields >> field; ++i) {
    values[i] = std::atoll(field.c_str());
  }
  out->ppid = static_cast<pid_t>(values[4]);
  static const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  out->own = (values[14] + values[15]) / tick;
  out->children = (values[16] + values[17]) / tick;
  return true;
}

}  // namespace process_cpu_internal

// The CPU used so far by every live process below this one (their reaped
// children included), grouped by the process name.
inline ChildCpu ReadChildCpu() {
  using process_cpu_internal::ProcStat;
  std::map<pid_t, ProcStat> all;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != name.npos) {
      continue;
    }
    ProcStat stat;
    const pid_t pid = static_cast<pid_t>(std::atoi(name.c_str()));
    if (process_cpu_internal::ReadStat(pid, &stat)) all[pid] = stat;
  }
  std::set<pid_t> below = {getpid()};
  // Parents may have larger pids than their children (pid wrap), so
  // repeat until nothing is added.
  for (bool grew = true; grew;) {
    grew = false;
    for (const auto& [pid, stat] : all) {
      if (below.count(stat.ppid) != 0 && below.insert(pid).second) grew = true;
    }
  }
  ChildCpu cpu;
  for (const pid_t pid : below) {
    if (pid == getpid()) continue;
    const ProcStat& stat = all[pid];
    const double seconds = stat.own + stat.children;
    if (stat.comm == "postgres") {
      cpu.postgres += seconds;
    } else if (stat.comm == "transeg-server") {
      cpu.replicas += seconds;
    } else if (stat.comm.rfind("python", 0) == 0 ||
               stat.comm.rfind("swift", 0) == 0 || stat.comm == "memcached") {
      cpu.object_store += seconds;
    } else {
      cpu.other += seconds;
    }
  }
  return cpu;
}

// CPU seconds (user + system, all threads) of this process so far, without
// its reaped children (the servers, which ReadChildCpu counts while alive).
inline double SelfCpuSeconds() {
  process_cpu_internal::ProcStat stat;
  return process_cpu_internal::ReadStat(getpid(), &stat) ? stat.own : 0;
}

// The whole machine's CPU time so far, every process of every user (from
// /proc/stat): busy (user, nice, system, irq, softirq, steal) and all
// (idle and iowait too), in seconds summed over the cores.
struct MachineCpu {
  double busy = 0;
  double all = 0;
};

inline MachineCpu ReadMachineCpu() {
  std::ifstream in("/proc/stat");
  std::string cpu;
  long long user = 0, nice = 0, system = 0, idle = 0, iowait = 0, irq = 0,
            softirq = 0, steal = 0;
  in >> cpu >> user >> nice >> system >> idle >> iowait >> irq >> softirq >>
      steal;
  const double tick = static_cast<double>(sysconf(_SC_CLK_TCK));
  const double busy = (user + nice + system + irq + softirq + steal) / tick;
  return {busy, busy + (idle + iowait) / tick};
}

// The 1-minute load average (/proc/loadavg); 0 when unreadable.
inline double LoadAverage1() {
  std::ifstream in("/proc/loadavg");
  double load = 0;
  in >> load;
  return load;
}

}  // namespace transeg::bench

#endif  // TRANSEG_TESTS_BENCH_PROCESS_CPU_H_
