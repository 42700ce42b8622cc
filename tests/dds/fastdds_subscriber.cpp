// A second DDS vendor on the wire: eProsima Fast DDS (Debian libfastrtps-dev 2.9), with types
// that fastddsgen generated from framework/idl/omniflow.idl alone, reads the omniflow profile
// topics a graph publishes with Cyclone DDS. No omniflow header: only the IDL is shared.
//
//   dds_fastdds_subscriber NAMESPACE TIMEOUT_S
//
// Reads rt/<ns>/filter_state (omniflow::FilterState) and rt/<ns>/tracking
// (omniflow::TrackingStatus); exit 0 when both gave at least 3 samples that pass the checks.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>

#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include "omniflowPubSubTypes.h"

using namespace eprosima::fastdds::dds;

namespace {
int failures = 0;
void expect(bool condition, const char* topic, const char* what) {
  if (!condition) {
    std::fprintf(stderr, "FAIL %s: %s\n", topic, what);
    ++failures;
  }
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s NAMESPACE TIMEOUT_S\n", argv[0]);
    return 2;
  }
  const std::string ns = argv[1];
  const double timeout_s = std::atof(argv[2]);

  // Loopback only, no shared memory, no data sharing (../shared/recipes/dds-interop-facts.md);
  // unicast discovery to 127.0.0.1 over the participant indices Cyclone's config uses (0-20).
  DomainParticipantQos pqos;
  pqos.transport().use_builtin_transports = false;
  auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
  udp->interfaceWhiteList.emplace_back("127.0.0.1");
  udp->maxInitialPeersRange = 21;
  pqos.transport().user_transports.push_back(udp);
  eprosima::fastrtps::rtps::Locator_t peer;
  eprosima::fastrtps::rtps::IPLocator::setIPv4(peer, 127, 0, 0, 1);
  pqos.wire_protocol().builtin.initialPeersList.push_back(peer);
  pqos.name("fastdds-subscriber");
  DomainParticipant* participant =
      DomainParticipantFactory::get_instance()->create_participant(0, pqos);
  if (participant == nullptr) {
    std::fprintf(stderr, "no Fast DDS participant\n");
    return 2;
  }
  TypeSupport state_type(new omniflow::FilterStatePubSubType());
  TypeSupport tracking_type(new omniflow::TrackingStatusPubSubType());
  state_type.register_type(participant);
  tracking_type.register_type(participant);
  Topic* state_topic = participant->create_topic("rt/" + ns + "/filter_state",
                                                 state_type.get_type_name(), TOPIC_QOS_DEFAULT);
  Topic* tracking_topic = participant->create_topic(
      "rt/" + ns + "/tracking", tracking_type.get_type_name(), TOPIC_QOS_DEFAULT);
  Subscriber* subscriber = participant->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
  DataReaderQos rqos = DATAREADER_QOS_DEFAULT;
  rqos.reliability().kind = BEST_EFFORT_RELIABILITY_QOS;
  rqos.history().depth = 16;
  rqos.endpoint().history_memory_policy =
      eprosima::fastrtps::rtps::PREALLOCATED_WITH_REALLOC_MEMORY_MODE;
  rqos.data_sharing().off();
  DataReader* state_reader = subscriber->create_datareader(state_topic, rqos);
  DataReader* tracking_reader = subscriber->create_datareader(tracking_topic, rqos);
  if (state_reader == nullptr || tracking_reader == nullptr) {
    std::fprintf(stderr, "no Fast DDS reader\n");
    return 2;
  }
  int states = 0, trackings = 0;
  const auto end = std::chrono::steady_clock::now() +
                   std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < end && (states < 3 || trackings < 3)) {
    omniflow::FilterState state;
    SampleInfo info;
    while (state_reader->take_next_sample(&state, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      expect(state.header().frame() == 1, "filter_state", "header.frame is not the world (1)");
      bool symmetric = true, positive = true;
      for (int i = 0; i < 6; ++i) {
        positive = positive && state.covariance()[static_cast<std::size_t>(i * 6 + i)] >= 0.0;
        for (int j = 0; j < 6; ++j)
          symmetric = symmetric && state.covariance()[static_cast<std::size_t>(i * 6 + j)] ==
                                       state.covariance()[static_cast<std::size_t>(j * 6 + i)];
      }
      expect(symmetric && positive, "filter_state",
             "covariance not symmetric with a >= 0 diagonal");
      expect(std::isfinite(state.state()[0]) && std::isfinite(state.state()[2]), "filter_state",
             "position not finite");
      if (states++ == 0) {
        std::printf("filter_state: t=%.3f s  x=%.3f z=%.3f theta=%.3f  sigma_x=%.4f\n",
                    static_cast<double>(state.header().stamp_ns()) * 1e-9, state.state()[0],
                    state.state()[2], state.state()[4], std::sqrt(state.covariance()[0]));
      }
    }
    omniflow::TrackingStatus tracking;
    while (tracking_reader->take_next_sample(&tracking, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      expect(tracking.state() <= 6, "tracking", "state out of range");
      expect(tracking.distance_to_target_m() >= 0.0, "tracking", "negative distance");
      if (trackings++ == 0) {
        std::printf("tracking: state %u, waypoint %u, %.2f m to it\n",
                    static_cast<unsigned>(tracking.state()), tracking.waypoint_index(),
                    tracking.distance_to_target_m());
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  expect(states >= 3, "filter_state", "fewer than 3 samples");
  expect(trackings >= 3, "tracking", "fewer than 3 samples");
  participant->delete_contained_entities();
  DomainParticipantFactory::get_instance()->delete_participant(participant);
  std::printf("%s: filter_state %d, tracking %d samples (Fast DDS)\n",
              failures == 0 ? "ok" : "FAILED", states, trackings);
  return failures == 0 ? 0 : 1;
}
