//! `dtsil-actor`: the actor process of dtsil-rs and its tools.
//!
//! Errors print one line on stderr; the exit code is 2 for a wrong command line and 1 for
//! anything else.

use clap::{Args, Parser, Subcommand};
use envs::render;
use envs::replay::{Replay, ReplayStep, parse_actions, replay};
use envs::{ENV_NAMES, Env, EnvFiles, make_env_from};
use protocol::Action;
use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "dtsil-actor", version, about = "DTSIL environments and actor")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a list of actions from a seeded reset and print every step and the return.
    Replay(ReplayArgs),
    /// Act in a training run: step envs, follow demonstrations, send episodes and rollouts.
    Run(ActArgs),
    /// Replay the user's demonstrations (a JSON array of {"actions": [...], "seed"?,
    /// "noops"?, "start"?}) in the run's env and send them to its buffer service
    /// (`dtsil-run --demos` does this before training starts).
    Demos(DemosArgs),
    /// Make the config's env as every actor will, reset it and take one action, and print
    /// what it gave (`dtsil-run` asks this of a Gymnasium env before it starts any process).
    CheckEnv(CheckEnvArgs),
}

#[derive(Args)]
struct CheckEnvArgs {
    #[command(flatten)]
    config: experiment::cli::ConfigArgs,
}

#[derive(Args)]
struct DemosArgs {
    /// The run, and the config whose env the demonstrations are replayed in.
    #[command(flatten)]
    run: experiment::cli::RunArgs,
    /// Replay and report the demonstrations without sending them (what dtsil-run does
    /// before it starts any process).
    #[arg(long)]
    check: bool,
    /// The demonstrations file.
    file: PathBuf,
}

#[derive(Args)]
struct ActArgs {
    #[command(flatten)]
    run: experiment::cli::RunArgs,
    /// This actor's number, 0 … actors.count − 1 (it seeds the actor's envs).
    #[arg(long, default_value_t = 0)]
    actor_id: u32,
    /// Keep finished episodes in this file until the buffer has them on disk, so that a
    /// restart of this actor sends what it had not had confirmed (dtsil-run gives
    /// `<run folder>/actor-N.outbox`).
    #[arg(long, value_name = "FILE")]
    outbox: Option<PathBuf>,
    /// The name of this host in the buffer's per-host figures (dtsil-run gives its
    /// `--host-name`).
    #[arg(long, value_name = "NAME", default_value_t = protocol::run::this_host())]
    host: String,
}

#[derive(Args)]
struct ReplayArgs {
    /// The environment: key-door-treasure, toy-montezuma, point-maze (built with the
    /// `mujoco` feature), montezuma (built with `atari`) or gymnasium (built with
    /// `gymnasium`; the env is the one --config declares).
    #[arg(long, value_parser = env_name)]
    env: String,
    /// gymnasium: the experiment config whose [env.gymnasium] declares the env (its
    /// warm-up too, unless --warmup gives one).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// A map file in the environment's format (default: the paper's map).
    #[arg(long, value_name = "PATH")]
    map: Option<PathBuf>,
    /// montezuma: the ROM montezuma_revenge.bin (default: where deploy/fetch-atari.sh puts it).
    #[arg(long, value_name = "PATH")]
    rom: Option<PathBuf>,
    /// montezuma: exactly this many raw no-op frames after the reset instead of the seed's
    /// draw from 0..=30.
    #[arg(long, value_name = "N")]
    noops: Option<usize>,
    /// Seed of the random warm-up.
    #[arg(long, default_value_t = 0, value_name = "S")]
    seed: u64,
    /// Random actions before step 0 (default: the domain's, 3 for key-door-treasure, 5 for
    /// toy-montezuma); 0 turns the warm-up off.
    #[arg(long, value_name = "N")]
    warmup: Option<usize>,
    /// Comma-separated actions, e.g. 3,3,0 (grid domains: 0 up, 1 down, 2 left, 3 right,
    /// 4 no-op; montezuma: ALE ids 0..=17), dx:dy pairs, or a JSON array ([[1,0],[0.5,-1]] for point-maze); @PATH reads
    /// them from a file.
    #[arg(long, value_parser = action_list, allow_hyphen_values = true)]
    actions: ActionList,
    /// Start every episode exactly at this position X,Y instead of the map's start with its
    /// noise (point-maze).
    #[arg(long, value_name = "X,Y", value_parser = position, allow_hyphen_values = true)]
    start: Option<[f64; 2]>,
    /// Print one JSON object {"return": R, "start": e_0, "steps": [...]} instead of a table.
    #[arg(long)]
    json: bool,
    /// Write a picture of the replayed trajectory to this PNG file.
    #[arg(long, value_name = "FILE")]
    png: Option<PathBuf>,
    /// Also print the trajectory as a text picture.
    #[arg(long)]
    picture: bool,
}

#[derive(Clone)]
struct ActionList(Vec<Action>);

fn action_list(s: &str) -> Result<ActionList, String> {
    match s.strip_prefix('@') {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| {
                format!("cannot read the actions file {path}: {e}; give an existing file after @")
            })?;
            parse_actions(&text).map_err(|e| format!("{path}: {e}"))
        }
        None => parse_actions(s),
    }
    .map(ActionList)
}

fn position(s: &str) -> Result<[f64; 2], String> {
    let parsed = s.split_once(',').and_then(|(x, y)| {
        let (x, y) = (x.trim().parse::<f64>().ok()?, y.trim().parse::<f64>().ok()?);
        (x.is_finite() && y.is_finite()).then_some([x, y])
    });
    parsed.ok_or_else(|| format!("`{s}` is not a position; write X,Y, e.g. 7,9"))
}

fn env_name(s: &str) -> Result<String, String> {
    if ENV_NAMES.contains(&s) {
        Ok(s.to_owned())
    } else {
        Err(format!(
            "unknown env `{s}`; valid names are: {}",
            ENV_NAMES.join(", ")
        ))
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return command_line_error(e),
    };
    let result = match cli.command {
        Command::Replay(args) => replay_command(args),
        Command::Run(args) => run_command(args),
        Command::Demos(args) => demos_command(args),
        Command::CheckEnv(args) => check_env_command(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(1)
        }
    }
}

/// Help and version print as clap writes them; a wrong command line becomes one line.
fn command_line_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
        eprintln!(
            "error: no subcommand given; use `dtsil-actor replay` or `dtsil-actor run` (see dtsil-actor --help)"
        );
        return ExitCode::from(2);
    }
    let rendered = e.render().to_string();
    let message: Vec<&str> = rendered
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .map(|l| l.trim())
        .collect();
    let message = message.join(" ");
    let message = message.strip_prefix("error: ").unwrap_or(&message);
    eprintln!("error: {message} (see dtsil-actor --help)");
    ExitCode::from(2)
}

fn run_command(args: ActArgs) -> Result<(), String> {
    experiment::report::init_logging();
    let config = args.run.config.load().map_err(|e| e.to_string())?;
    actor::run::run_actor(
        &args.run.run,
        &config,
        args.actor_id,
        &args.host,
        args.outbox.as_deref(),
    )
    .map_err(|e| e.to_string())
}

fn demos_command(args: DemosArgs) -> Result<(), String> {
    experiment::report::init_logging();
    let config = args.run.config.load().map_err(|e| e.to_string())?;
    let demos = actor::demos::read(&args.file).map_err(|e| e.to_string())?;
    let episodes = actor::demos::replay_all(&config, &demos).map_err(|e| e.to_string())?;
    if !args.check {
        actor::demos::send(&args.run.run, &episodes).map_err(|e| e.to_string())?;
    }
    for (i, actor::demos::Replayed { episode, .. }) in episodes.iter().enumerate() {
        let total: f64 = episode.steps.iter().map(|s| f64::from(s.reward)).sum();
        println!(
            "demonstration {}: return {total} in {} steps, ending at {}",
            i + 1,
            episode.steps.len(),
            episode.steps.last().map_or(episode.start, |s| s.embedding)
        );
    }
    Ok(())
}

/// An action as the command line writes it: `3`, or `dx:dy`.
fn action_text(action: &Action) -> String {
    match action {
        Action::Discrete(a) => a.to_string(),
        Action::Continuous([dx, dy]) => format!("{dx}:{dy}"),
    }
}

/// One reset and one action in the config's env, as an actor makes it.
fn check_env_command(args: CheckEnvArgs) -> Result<(), String> {
    let config = args.config.load().map_err(|e| e.to_string())?;
    let env = &config.env;
    let files = EnvFiles::from(env.files());
    let mut made = make_env_from(&env.name, files, env.warmup).map_err(|e| e.to_string())?;
    let action = match made.action_space() {
        envs::ActionSpace::Discrete { .. } => Action::Discrete(0),
        envs::ActionSpace::Continuous { .. } => Action::Continuous([0.0, 0.0]),
    };
    let done = replay(made.as_mut(), config.run.seed, &[action]).map_err(|e| e.to_string())?;
    let step = &done.steps[0];
    println!(
        "{}: e_0 {}, after action {}: e_1 {} (fields {}), reward {}, done {}",
        made.name(),
        done.start,
        action_text(&step.action),
        step.embedding,
        made.embedding_fields().join(", "),
        step.reward,
        step.done
    );
    Ok(())
}

/// The env a replay runs in: `--config`'s for gymnasium, else the named one.
fn replay_env(args: &ReplayArgs) -> Result<Box<dyn Env>, String> {
    let config = match &args.config {
        Some(path) => Some(
            experiment::config::ExperimentConfig::load_with(Some(path), &[])
                .map_err(|e| e.to_string())?,
        ),
        None if args.env == envs::gymnasium::NAME => {
            return Err(
                "--env gymnasium needs --config FILE, whose [env.gymnasium] declares the env"
                    .into(),
            );
        }
        None => None,
    };
    let gymnasium = config.as_ref().and_then(|c| c.env.gymnasium.as_ref());
    let warmup = args
        .warmup
        .or_else(|| config.as_ref().and_then(|c| c.env.warmup));
    let files = EnvFiles::from((args.map.as_deref(), args.rom.as_deref(), gymnasium));
    make_env_from(&args.env, files, warmup).map_err(|e| e.to_string())
}

fn replay_command(args: ReplayArgs) -> Result<(), String> {
    let mut env = replay_env(&args)?;
    if let Some(start) = args.start {
        env.fix_start(start)?;
    }
    if let Some(noops) = args.noops {
        env.fix_noops(noops)?;
    }
    let outcome = replay(env.as_mut(), args.seed, &args.actions.0);
    let mut out = io::stdout().lock();
    let written = match &outcome {
        Ok(done) => {
            if args.json {
                writeln!(out, "{}", done.to_json())
            } else {
                write_table(&mut out, env.as_ref(), &args, done)
            }
        }
        // The steps before the refused one are shown in the table; JSON stays all or nothing.
        Err(failed) if !args.json => write_table(&mut out, env.as_ref(), &args, &failed.replay),
        Err(_) => Ok(()),
    };
    // A closed pipe (`| head`) is not an error of the replay.
    if let Err(e) = written
        && e.kind() != io::ErrorKind::BrokenPipe
    {
        return Err(format!("cannot write to stdout: {e}"));
    }
    let done = outcome.map_err(|e| e.to_string())?;
    if let Some(path) = &args.png {
        let picture = render::trajectory_image(env.canvas(), &done.embeddings());
        render::save_png(&picture, path).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn write_table(
    out: &mut impl Write,
    env: &dyn Env,
    args: &ReplayArgs,
    replay: &Replay,
) -> io::Result<()> {
    writeln!(
        out,
        "{}: seed {}, warm-up {}, time limit {} steps, start {}",
        env.name(),
        args.seed,
        match args.noops {
            Some(n) => format!("{n} raw no-op frames"),
            None if env.observation_shape().is_some() => {
                format!("0..={} raw no-op frames", env.warmup())
            }
            None => format!("{} random actions", env.warmup()),
        },
        env.time_limit(),
        replay.start
    )?;
    writeln!(
        out,
        "{:>5}  {:>6}  {:<24}  {:>7}  done",
        "t", "action", "embedding", "reward"
    )?;
    for ReplayStep {
        t,
        action,
        embedding,
        reward,
        done,
        details,
    } in &replay.steps
    {
        let action = action_text(action);
        let embedding = embedding.to_string();
        let details: String = details
            .iter()
            .map(|(name, v)| format!("  {name} {v:.4}"))
            .collect();
        writeln!(
            out,
            "{t:>5}  {action:>6}  {embedding:<24}  {reward:>7}  {done}{details}"
        )?;
    }
    let over = if env.is_done() { ", episode over" } else { "" };
    writeln!(
        out,
        "return {} after {} steps{over}",
        replay.total_return(),
        replay.steps.len()
    )?;
    if args.picture {
        write!(
            out,
            "{}",
            render::trajectory_text(env.canvas(), &replay.embeddings())
        )?;
        writeln!(out, "{}", render::TEXT_LEGEND)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
