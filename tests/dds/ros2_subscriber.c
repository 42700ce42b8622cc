/* An independent ROS 2 profile subscriber: Cyclone DDS's C API and types that idlc compiled
 * from the .msg definitions in msg/ (msg_to_idl.py), with no omniflow header, reading the
 * topics as a ROS 2 node (rmw_cyclonedds_cpp) would: rt/<namespace>/<topic>, the ROS 2 DDS type
 * names, XCDR1.
 *
 *   dds_ros2_subscriber NAMESPACE TIMEOUT_S                 read odom, map, plan, wheel_speeds
 *   dds_ros2_subscriber NAMESPACE TIMEOUT_S goal X Y FRAME  publish one goal_pose, as RViz does
 *
 * Exit 0 when every topic gave samples that pass the checks below, 1 otherwise. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dds/dds.h"
#include "ros2_from_msg.h"

static int failures = 0;

static void expect(int condition, const char* topic, const char* what) {
  if (!condition) {
    fprintf(stderr, "FAIL %s: %s\n", topic, what);
    ++failures;
  }
}

static dds_entity_t reader_for(dds_entity_t participant, const dds_topic_descriptor_t* type,
                               const char* ns, const char* name, int reliable_latched) {
  char topic_name[256];
  snprintf(topic_name, sizeof topic_name, "rt/%s/%s", ns, name);
  dds_entity_t topic = dds_create_topic(participant, type, topic_name, NULL, NULL);
  dds_qos_t* qos = dds_create_qos();
  if (reliable_latched) {
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
    dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
  } else {
    dds_qset_reliability(qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  }
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 8);
  dds_entity_t reader = dds_create_reader(participant, topic, qos, NULL);
  dds_delete_qos(qos);
  if (reader < 0) {
    fprintf(stderr, "cannot read %s: %s\n", topic_name, dds_strretcode(reader));
    exit(2);
  }
  return reader;
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int send_goal(dds_entity_t participant, const char* ns, double x, double y,
                     const char* frame, double timeout_s) {
  char topic_name[256];
  snprintf(topic_name, sizeof topic_name, "rt/%s/goal_pose", ns);
  dds_entity_t topic = dds_create_topic(participant, &geometry_msgs_msg_dds__PoseStamped__desc,
                                        topic_name, NULL, NULL);
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_entity_t writer = dds_create_writer(participant, topic, qos, NULL);
  dds_delete_qos(qos);
  const double end = now_s() + timeout_s;
  dds_publication_matched_status_t matched = {0};
  while (matched.current_count == 0 && now_s() < end) {
    dds_sleepfor(DDS_MSECS(20));
    dds_get_publication_matched_status(writer, &matched);
  }
  if (matched.current_count == 0) {
    fprintf(stderr, "FAIL goal_pose: nobody reads %s\n", topic_name);
    return 1;
  }
  geometry_msgs_msg_dds__PoseStamped_ goal;
  memset(&goal, 0, sizeof goal);
  struct timespec wall;
  clock_gettime(CLOCK_REALTIME, &wall);
  goal.header.stamp.sec = (int32_t)wall.tv_sec;
  goal.header.stamp.nanosec = (uint32_t)wall.tv_nsec;
  goal.header.frame_id = (char*)frame;
  goal.pose.position.x = x;
  goal.pose.position.y = y;
  goal.pose.orientation.w = 1.0;
  const dds_return_t rc = dds_write(writer, &goal);
  dds_sleepfor(DDS_MSECS(200)); /* let the reliable protocol deliver it before we leave */
  printf("goal_pose: sent (%g, %g) in frame '%s': %s\n", x, y, frame, dds_strretcode(rc));
  return rc == DDS_RETCODE_OK ? 0 : 1;
}

int main(int argc, char** argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: %s NAMESPACE TIMEOUT_S [goal X Y FRAME]\n", argv[0]);
    return 2;
  }
  const char* ns = argv[1];
  const double timeout_s = atof(argv[2]);
  dds_entity_t participant = dds_create_participant(DDS_DOMAIN_DEFAULT, NULL, NULL);
  if (participant < 0) {
    fprintf(stderr, "no participant: %s\n", dds_strretcode(participant));
    return 2;
  }
  if (argc == 7 && strcmp(argv[3], "goal") == 0) {
    const int rc = send_goal(participant, ns, atof(argv[4]), atof(argv[5]), argv[6], timeout_s);
    dds_delete(participant);
    return rc;
  }
  dds_entity_t odom = reader_for(participant, &nav_msgs_msg_dds__Odometry__desc, ns, "odom", 0);
  dds_entity_t map =
      reader_for(participant, &nav_msgs_msg_dds__OccupancyGrid__desc, ns, "map", 1);
  dds_entity_t plan = reader_for(participant, &nav_msgs_msg_dds__Path__desc, ns, "plan", 1);
  dds_entity_t wheels =
      reader_for(participant, &sensor_msgs_msg_dds__JointState__desc, ns, "wheel_speeds", 0);
  int odom_seen = 0, map_seen = 0, plan_seen = 0, wheels_seen = 0;
  const double end = now_s() + timeout_s;
  while (now_s() < end && (odom_seen < 3 || map_seen < 1 || plan_seen < 1 || wheels_seen < 3)) {
    void* samples[8] = {NULL};
    dds_sample_info_t infos[8];
    int n = dds_take(odom, samples, infos, 8, 8);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const nav_msgs_msg_dds__Odometry_* o = samples[k];
      const geometry_msgs_msg_dds__Quaternion_* q = &o->pose.pose.orientation;
      const double norm = sqrt(q->x * q->x + q->y * q->y + q->z * q->z + q->w * q->w);
      expect(strcmp(o->header.frame_id, "map") == 0, "odom", "header.frame_id is not map");
      expect(strcmp(o->child_frame_id, "base_link") == 0, "odom", "child_frame_id not base_link");
      expect(fabs(norm - 1.0) < 1e-9 && q->x == 0.0 && q->y == 0.0, "odom",
             "orientation is not a unit rotation about z");
      expect(o->pose.pose.position.z == 0.0, "odom", "position z is not 0 (the ground)");
      expect(o->pose.covariance[0] > 0.0 && o->pose.covariance[7] > 0.0 &&
                 o->pose.covariance[35] > 0.0,
             "odom", "pose covariance diagonal (x, y, yaw) not positive");
      if (odom_seen++ == 0) {
        printf("odom: t=%d.%09u x=%.3f y=%.3f yaw=%.3f vx=%.3f\n", o->header.stamp.sec,
               o->header.stamp.nanosec, o->pose.pose.position.x, o->pose.pose.position.y,
               2.0 * atan2(q->z, q->w), o->twist.twist.linear.x);
      }
    }
    if (n > 0) dds_return_loan(odom, samples, n);
    n = dds_take(map, samples, infos, 8, 8);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const nav_msgs_msg_dds__OccupancyGrid_* g = samples[k];
      expect(strcmp(g->header.frame_id, "map") == 0, "map", "header.frame_id is not map");
      expect(g->info.resolution > 0.0F, "map", "resolution not positive");
      expect(g->data._length == g->info.width * g->info.height, "map",
             "data length is not width x height");
      unsigned blocked = 0, unknown = 0, bad = 0;
      for (uint32_t c = 0; c < g->data._length; ++c) {
        const int8_t v = g->data._buffer[c];
        if (v == 100) ++blocked;
        else if (v == -1) ++unknown;
        else if (v < 0 || v > 100) ++bad;
      }
      expect(bad == 0, "map", "cell values outside -1..100");
      expect(blocked > 0, "map", "no blocked cell");
      printf("map: %ux%u cells of %.3f m, origin (%.2f, %.2f), %u blocked, %u unknown\n",
             g->info.width, g->info.height, g->info.resolution, g->info.origin.position.x,
             g->info.origin.position.y, blocked, unknown);
      ++map_seen;
    }
    if (n > 0) dds_return_loan(map, samples, n);
    n = dds_take(plan, samples, infos, 8, 8);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const nav_msgs_msg_dds__Path_* p = samples[k];
      expect(strcmp(p->header.frame_id, "map") == 0, "plan", "header.frame_id is not map");
      expect(p->poses._length > 0, "plan", "no poses");
      for (uint32_t i = 0; i < p->poses._length; ++i)
        expect(strcmp(p->poses._buffer[i].header.frame_id, "map") == 0, "plan",
               "a pose is not in map");
      if (p->poses._length > 0) {
        const geometry_msgs_msg_dds__Point_* last = &p->poses._buffer[p->poses._length - 1].pose.position;
        printf("plan: %u poses, ending at (%.2f, %.2f)\n", p->poses._length, last->x, last->y);
      }
      ++plan_seen;
    }
    if (n > 0) dds_return_loan(plan, samples, n);
    n = dds_take(wheels, samples, infos, 8, 8);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const sensor_msgs_msg_dds__JointState_* j = samples[k];
      expect(j->name._length == 3 && j->velocity._length == 3, "wheel_speeds",
             "not three named wheels with velocities");
      if (j->name._length == 3 && wheels_seen == 0) {
        printf("wheel_speeds: %s %.3f, %s %.3f, %s %.3f rad/s\n", j->name._buffer[0],
               j->velocity._buffer[0], j->name._buffer[1], j->velocity._buffer[1],
               j->name._buffer[2], j->velocity._buffer[2]);
      }
      ++wheels_seen;
    }
    if (n > 0) dds_return_loan(wheels, samples, n);
    dds_sleepfor(DDS_MSECS(10));
  }
  expect(odom_seen >= 3, "odom", "fewer than 3 samples");
  expect(map_seen >= 1, "map", "no sample (a late joiner must get the latched map)");
  expect(plan_seen >= 1, "plan", "no sample");
  expect(wheels_seen >= 3, "wheel_speeds", "fewer than 3 samples");
  dds_delete(participant);
  printf("%s: odom %d, map %d, plan %d, wheel_speeds %d samples\n",
         failures == 0 ? "ok" : "FAILED", odom_seen, map_seen, plan_seen, wheels_seen);
  return failures == 0 ? 0 : 1;
}
